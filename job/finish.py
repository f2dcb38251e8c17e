"""A job's finish, the one way outputs are made from parts, for a drive's job, a fleet's drive and a fusion
re-run alike: the parts merged as they land (``OutputsMerge``: ``frames.parquet`` through the temporal
pass, ``annotated.mcap`` with the drive's calibrations and GPS fixes, the Foxglove layout), and
``run.json``'s record of the run (``run_record``); the report is built from those.

Where the drive's other topics come from is the only difference: a drive's job reads its calibrations
and GPS fixes from the drive, a re-run copies them from the job it reads (``job.side_messages``).
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from job.config import JobConfig
from job.identity import PROJECT, project_version
from job.memory import give_back
from job.merge import OutputMerge, Part, Slot
from job.result import JobError
from job.side_messages import SideMessages
from reports.config import ReportsConfig
from reports.durable import write_bytes_durably
from reports.foxglove_layout import layout_json
from reports.layout import ANNOTATED_MCAP, FOXGLOVE_LAYOUT, FRAMES_PARQUET, RUN_JSON
from reports.report import build_report
from reports.run_json import build_run_info, describe_outputs, write_run_json
from reports.text import display_text


class OutputsMerge:
    """A drive's outputs in ``out_dir``, merged as its parts are ``add``-ed (in any order: each row goes
    out once every part before it is in, ``job.merge``); ``close`` once all are in gives the files."""

    def __init__(
        self,
        out_dir: Path,
        slots: Sequence[Slot],
        config: JobConfig,
        topics: Sequence[str],
        side: SideMessages,
    ) -> None:
        self.out_dir, self.topics, self.side = Path(out_dir), list(topics), side
        self.drive = config.drive_name
        self.files = {"frames": self.out_dir / FRAMES_PARQUET, "mcap": self.out_dir / ANNOTATED_MCAP}
        self.merge = OutputMerge(
            slots,
            self.files["frames"],
            self.files["mcap"],
            side,
            config.postproc,
            config.fusion,
            config.reports,
        )
        self.rows = self.messages = 0  # what the parts added hold

    def add(self, part: Part) -> None:
        self.rows += part.unit.rows
        self.messages += part.unit.messages
        self.merge.add(part)

    def close(self) -> dict[str, Path]:
        """The outputs in place (``frames``, ``mcap``, ``layout``); a count that differs from the parts'
        is a bug, said in one sentence."""
        rows, messages = self.merge.close()
        if rows != self.rows or messages != self.messages + self.merge.extra_messages:
            raise JobError(
                f"merging the parts in {self.out_dir} gave {rows} rows and {messages} messages where the "
                "units recorded other counts; this is a bug, please report it"
            )
        layout = layout_json(self.topics, self.side.calibrated, self.side.gps)
        return {**self.files, "layout": write_bytes_durably(self.out_dir / FOXGLOVE_LAYOUT, layout)}

    def describe(self, info: Mapping[str, Any]) -> None:
        """The job in the MCAP itself: a ``Metadata`` record (``JOB_METADATA``) of ``mcap_metadata(info)``."""
        self.merge.mcap.add_metadata(JOB_METADATA, mcap_metadata(self.drive, info))

    def abort(self) -> None:
        self.merge.abort()


#: The name of the annotated MCAP's ``Metadata`` record of the job.
JOB_METADATA = "roadconf.job"


def mcap_metadata(drive: str, info: Mapping[str, Any]) -> dict[str, str]:
    """What a reviewer opening the MCAP should see of the job (strings, as MCAP metadata holds; the
    nested ones as JSON): the drive, its inputs, the settings, the rule that made the map, the
    checkpoints with their sha256, the device and the libraries' versions. Nothing that changes from
    one run of the same job to the next."""
    as_json = lambda value: json.dumps(value, sort_keys=True, allow_nan=False)  # noqa: E731
    checkpoints = info.get("checkpoints") or {}
    data = {
        "drive": drive,
        "program": f"{PROJECT} {project_version()}",
        "inputs": as_json([i.get("path") for i in info.get("inputs") or ()]),
        "settings": as_json(info.get("settings") or {}),
        "fusion_rule": as_json(info.get("fusion_rule") or {}),
        "device": as_json(info.get("device") or {}),
        "libraries": as_json(info.get("libraries") or {}),
    }
    for name, described in checkpoints.items():
        data[f"checkpoint.{name}"] = f"{described.get('path')} sha256:{described.get('sha256')}"
    return {display_text(k): display_text(v) for k, v in data.items()}  # a path that is not UTF-8


#: A drive's part of its finish, wherever its merge runs: given run.json's content, the outputs in
#: place (``finish_outputs``); returns their files and the side topics' counts.
FinishOutputs = Callable[[dict[str, Any]], tuple[dict[str, Path], dict[str, Any]]]


def finish_outputs(merge: OutputsMerge, info: dict[str, Any], reports: ReportsConfig) -> dict[str, Path]:
    """A drive's merge ended (every part in), ``run.json`` written (``info``, with the side topics'
    counts) and the report built from them; on a failure no ``run.json`` is left (only a finished job
    has one) and the merge's unfinished files are deleted."""
    try:
        merge.describe(info)
        files = merge.close()
    except BaseException:
        merge.abort()
        raise
    give_back()  # the merge's memory back to the system, before the report allocates its own
    info = {**info, "side_topics": merge.side.counts, "outputs": describe_outputs(merge.out_dir)}
    files["run"] = write_run_json(merge.out_dir / RUN_JSON, info)
    try:
        files["report"] = build_report(merge.out_dir, reports)
    except BaseException:
        files["run"].unlink(missing_ok=True)
        raise
    return files


def merge_outputs(
    out_dir: Path, parts: Sequence[Part], config: JobConfig, topics: Sequence[str], side: SideMessages
) -> dict[str, Path]:
    """``frames.parquet``, ``annotated.mcap`` and ``foxglove_layout.json`` in ``out_dir`` from parts that
    have all landed (a fusion re-run's)."""
    slots = [Slot(p.unit.number, p.unit.source, p.unit.topic, p.unit.start) for p in parts]
    merge = OutputsMerge(out_dir, slots, config, topics, side)
    try:
        for part in parts:
            merge.add(part)
        return merge.close()
    except BaseException:
        merge.abort()
        raise


def _outputs(out_dir: Path) -> dict[str, Any]:
    """The outputs as run.json describes them, once they are in place (``finish_outputs`` adds it
    where they are made)."""
    merged = all((Path(out_dir) / name).is_file() for name in (FRAMES_PARQUET, ANNOTATED_MCAP))
    return describe_outputs(out_dir) if merged else {}


def run_record(
    *,
    out_dir: Path,
    config: JobConfig,
    inputs: Sequence[Mapping[str, Any]],
    topics: Sequence[str],
    checkpoints: Mapping[str, Mapping[str, Any]],
    libraries: Mapping[str, Any],
    device: Mapping[str, Any] | str,
    algorithms: Sequence[Mapping[str, Any]],
    started: datetime,
    finished: datetime,
    status_counts: Counter[str] | Mapping[str, int],
    timing: Mapping[str, Any],
    warnings: Sequence[str],
    side_topics: Mapping[str, Any],
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """``run.json``'s content for a finished job or re-run (``reports.run_json`` lays it out)."""
    whole = timing.get("whole_s") or 0.0
    ok, total = status_counts.get("ok", 0), sum(status_counts.values())
    return build_run_info(
        inputs=inputs,
        topics=list(topics),
        settings=config.settings(),
        checkpoints=checkpoints,
        libraries=libraries,
        device=device,
        started=started,
        finished=finished,
        status_counts=status_counts,
        extra={
            "warnings": list(dict.fromkeys(warnings)),
            "algorithms": list(algorithms),
            "side_topics": dict(side_topics),
            "outputs": _outputs(out_dir),
            "timing": dict(timing),
            # the timing's own where it has one (one figure, wherever it is shown); none processed: no rate
            "frames_per_s": timing.get("frames_per_s", round(ok / whole, 3) if whole > 0 and ok else None),
            "frames_considered_per_s": round(total / whole, 3) if whole > 0 else None,
            **(extra or {}),
        },
    )
