"""A job's finish, the one way outputs are made from parts, for a drive's job and a fusion re-run alike:
the parts merged into ``frames.parquet`` (through the temporal pass) and ``annotated.mcap`` (with the
temporal pass's messages and the drive's other topics'), the Foxglove layout, and ``run.json``'s
record of the run (``run_record``); the report is built from those.

Where the drive's other topics come from is the only difference: a drive's job reads its calibrations
and GPS fixes from the drive (``DriveSide``), a re-run copies them from the job it reads
(``CopiedSide``).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Protocol

from ingest import Drive
from job.config import JobConfig
from job.merge import Part, extra_part, merge_annotated, merge_frames
from job.result import JobError
from job.side_messages import copy_side_messages, write_side_messages
from job.temporal_pass import TemporalPass
from job.workdir import side_part_path, temporal_part_path
from reports.durable import write_bytes_durably
from reports.foxglove_layout import layout_json
from reports.layout import ANNOTATED_MCAP, FOXGLOVE_LAYOUT, FRAMES_PARQUET
from reports.mcap_writer import McapAnnotatedWriter
from reports.run_json import build_run_info, describe_outputs


@dataclass
class SideWritten:
    """The drive's other topics, written: the closed writer, the calibrated image topics, the GPS
    topics, and what run.json counts of them."""

    writer: McapAnnotatedWriter
    calibrated: set[str]
    gps: list[str]
    counts: dict[str, Any] = field(default_factory=dict)


class SideSource(Protocol):
    def write(self, frames: Path, dest: Path, config: JobConfig) -> SideWritten: ...


@dataclass
class DriveSide:
    """A drive's calibrations and GPS fixes, read from it (``ingest.side_topics``, checked)."""

    drive: Drive

    def write(self, frames: Path, dest: Path, config: JobConfig) -> SideWritten:
        calibrations, calibration_counts = self.drive.calibrations()
        fixes, fix_counts = self.drive.gps_fixes()
        writer = write_side_messages(frames, calibrations, fixes, dest, config.reports)
        counts = {"calibrations": calibration_counts.as_json(), "gps_fixes": fix_counts.as_json()}
        return SideWritten(writer, {t for _, t in calibrations}, sorted({f.topic for f in fixes}), counts)


@dataclass
class CopiedSide:
    """The calibration and GPS messages of a finished job's MCAP, copied (what it counted of them)."""

    mcap: Path | None
    counts: dict[str, Any] = field(default_factory=dict)

    def write(self, frames: Path, dest: Path, config: JobConfig) -> SideWritten:
        if self.mcap is None:
            writer = McapAnnotatedWriter(dest, config.reports)
            writer.close()
            return SideWritten(writer, set(), [], self.counts)
        writer, calibrated, gps = copy_side_messages(self.mcap, dest, config.reports)
        return SideWritten(writer, calibrated, gps, self.counts)


def merge_outputs(
    out_dir: Path, parts: Sequence[Part], config: JobConfig, topics: Sequence[str], side: SideSource,
    expected_rows: int | None = None,
) -> tuple[dict[str, Path], SideWritten]:  # fmt: skip
    """``frames.parquet``, ``annotated.mcap`` and ``foxglove_layout.json`` in ``out_dir`` from the parts
    (see the module docstring); their files, and the side topics written. ``expected_rows``: what the
    units recorded (a difference is a bug, said in one sentence)."""
    files = {"frames": out_dir / FRAMES_PARQUET, "mcap": out_dir / ANNOTATED_MCAP}
    n = max((p.unit.number for p in parts), default=-1) + 1
    temporal_path, side_path = temporal_part_path(out_dir), side_part_path(out_dir)
    temporal = TemporalPass(config.postproc, config.fusion, config.reports, temporal_path)
    rows = merge_frames(parts, files["frames"], config.reports, temporal)
    written = side.write(files["frames"], side_path, config)
    merged = [*parts, extra_part(temporal, temporal_path, n), extra_part(written.writer, side_path, n + 1)]
    messages = merge_annotated(merged, files["mcap"], config.reports)
    counted = sum(p.unit.messages for p in merged)
    if (expected_rows is not None and rows != expected_rows) or messages != counted:
        raise JobError(
            f"merging the parts in {out_dir} gave {rows} rows and {messages} messages where the units "
            "recorded other counts; this is a bug, please report it"
        )
    layout = layout_json(topics, written.calibrated, written.gps)
    files["layout"] = write_bytes_durably(out_dir / FOXGLOVE_LAYOUT, layout)
    return files, written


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
        inputs=inputs, topics=list(topics), settings=config.settings(), checkpoints=checkpoints,
        libraries=libraries, device=device, started=started, finished=finished, status_counts=status_counts,
        extra={
            "warnings": list(dict.fromkeys(warnings)),
            "algorithms": list(algorithms),
            "side_topics": dict(side_topics),
            "outputs": describe_outputs(out_dir),
            "timing": dict(timing),
            "frames_per_s": round(ok / whole, 3) if whole > 0 else None,
            "frames_considered_per_s": round(total / whole, 3) if whole > 0 else None,
            **(extra or {}),
        },
    )  # fmt: skip
