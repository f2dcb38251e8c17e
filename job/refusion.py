"""Re-run fusion from a finished job's outputs alone, without the networks.

The stored ENet road masks and LaneNet instance maps of ``FROM_DIR/frames.parquet`` go through
post-processing and fusion again under new settings (another rule, lane limit, output size...); the input
frames for the new MCAP come from ``FROM_DIR/annotated.mcap``. The source is checked against itself
first (``job.refusion_source``). Failed rows are carried over as they were; a row whose stored masks
are damaged or of the wrong size (``reports.parquet_reader``), or that is damaged otherwise
(``job.refusion_source.row_problem``), becomes a failed row saying so.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Iterator, Mapping
from dataclasses import replace
from datetime import UTC, datetime
from itertools import islice
from pathlib import Path
from typing import Any

import numpy as np

from common import status
from fusion import RoadAlgorithm
from fusion.registry import provenance
from job.config import JobConfig
from job.finish import merge_outputs, run_record
from job.frames import fused_record
from job.identity import fusion_rule_of, library_versions
from job.manifest import UnitDone
from job.memory import use_system_allocator
from job.merge import Part
from job.progress import Progress
from job.refusion_settings import from_source, settings_record
from job.refusion_source import RefusionSource, missing_frame, open_source, row_problem
from job.result import JobError, JobResult
from job.side_messages import SideMessages
from job.units import open_algorithms
from job.workdir import (
    check_new_out_dir,
    lock_out_dir,
    part_paths,
    remove_parts,
    unlock_out_dir,
)
from reports.errors import OutputReadError, ReportsError
from reports.layout import ANNOTATED_MCAP, FRAMES_PARQUET, RUN_JSON
from reports.outputs import DriveOutputs
from reports.parquet_reader import StoredMasks, iter_masks
from reports.records import FrameRecord
from reports.report import build_report
from reports.run_json import write_run_json
from reports.samples import read_frame_messages

_CHUNK = 64


def _chunks(rows: Iterator[StoredMasks]) -> Iterator[list[StoredMasks]]:
    while chunk := list(islice(rows, _CHUNK)):
        yield chunk


def fused_again(
    stored: StoredMasks, image: np.ndarray | None, algorithms: list[RoadAlgorithm], config: JobConfig
) -> FrameRecord:
    """The row again, with post-processing and fusion re-run on its stored masks (a damaged row becomes
    a ``decode_error`` row saying why)."""
    problem = row_problem(stored)
    if problem is not None:
        fields = {**stored.info_fields(), "status": status.DECODE_ERROR, "error": problem}
        return FrameRecord.of(StoredMasks(**fields), image=image)
    if not stored.ok:
        return FrameRecord.of(stored.info, image=image)
    masks = {
        "enet_road": stored.enet_road,
        "lanenet_binary": stored.lanenet_binary,
        "lanenet_instances": stored.lanenet_instances,
        "cluster_capped": bool(stored.cluster_capped),
    }
    return fused_record(FrameRecord.of(stored.info, image=image, **masks), algorithms, config.fusion)


def _whole(outputs: DriveOutputs, frames: Path, mcap: Path) -> Part:
    """The re-run's rows and messages, written in the drive's order already, as the one part of the merge."""
    counts = dict(outputs.status_counts)
    done = UnitDone(
        number=0,
        source="",
        topic="",
        start=0,
        stop=0,
        rows=sum(counts.values()),
        status_counts=counts,
        cluster_capped=outputs.cluster_capped,
        messages=outputs.message_count,
        time_range=outputs.time_range,
        parquet_bytes=frames.stat().st_size,
        mcap_bytes=mcap.stat().st_size,
    )
    return Part(done, frames, mcap)


def rerun_fusion(
    from_dir: Path,
    config: JobConfig,
    given: Mapping[str, Mapping[str, Any]] | None = None,
    started_at: float | None = None,
) -> JobResult:
    """Write ``config.out_dir`` from ``from_dir``'s stored masks under ``config``'s post-processing and
    fusion settings; raises ``JobError`` with one sentence when it cannot. ``given``: the settings the
    command line gave (section: {field: value}): the re-run starts from the source job's settings and
    changes only those (``job.refusion_settings``); None: ``config``'s as they are. ``started_at``:
    epoch seconds the process began (its time counts from there, as a job's does; default now)."""
    started_at = time.time() if started_at is None else started_at
    started = datetime.fromtimestamp(started_at, UTC)
    t0 = time.perf_counter() - max(time.time() - started_at, 0.0)
    use_system_allocator()
    from_dir, out_dir = Path(from_dir), Path(config.out_dir)
    if from_dir.resolve() == out_dir.resolve():
        raise JobError("re-running fusion needs a new --out directory; it never overwrites the job it reads")
    source = open_source(from_dir)
    if given is not None:
        config = from_source(source.run, config, given, from_dir)
    if not config.drive:  # the source's drive, in the rows and in run.json, whatever the folders' names
        config = replace(config, drive=source.drive)
    lock = lock_out_dir(out_dir)
    try:
        check_new_out_dir(out_dir)
        return _rerun(source, config, started, t0, settings_record(source.run, config, given))
    finally:
        unlock_out_dir(lock)


def _warnings(source: RefusionSource, config: JobConfig, algorithms: list[RoadAlgorithm]) -> list[str]:
    """The source job's warnings (about the masks it stored, which the re-run fuses), this run's, and
    what an algorithm that reads the frames sees of them in a re-run."""
    said = [w for w in source.run.get("warnings", []) if isinstance(w, str)]
    readers = [a.name for a in algorithms if "image" in a.needs]
    if readers:
        names = ", ".join(repr(n) for n in readers)
        said.append(
            f"{names} read the frames as {source.folder}/{ANNOTATED_MCAP} holds them (a raw frame "
            f"stored as a JPEG of quality {config.reports.jpeg_quality}; a JPEG frame as recorded), "
            "not the drive's own: on raw frames its regions can differ from those of a run on the "
            "drive"
        )
    return [*said, *config.warnings()]


def _rerun(
    source: RefusionSource, config: JobConfig, started: datetime, t0: float, settings: Mapping[str, Any]
) -> JobResult:
    from_dir, out_dir = source.folder, Path(config.out_dir)
    total, old_run, mcap = source.rows, source.run, source.mcap
    algorithms = open_algorithms(config)
    checkpoints = old_run["checkpoints"]  # the stored masks are their networks'
    made_by = [provenance(a, checkpoints) for a in algorithms]
    fusion_rule = fusion_rule_of(config, made_by)
    if mcap is None:
        blind = [a.name for a in algorithms if "image" in a.needs]
        if blind:
            raise JobError(
                f"cannot re-run fusion from {from_dir}: the algorithm {blind[0]!r} needs the "
                f"frames, and it has no {ANNOTATED_MCAP}"
            )
    progress = Progress(total, config.progress, config.log_every_s)
    counts: Counter[str] = Counter()
    frames_part, mcap_part = part_paths(out_dir, 0)  # one part, then the job's merge with the temporal pass
    frames_part.parent.mkdir(exist_ok=True)
    try:
        written = replace(config.reports, row_group_rows=config.reports.table_row_group_rows)  # a whole table
        with DriveOutputs(
            frames_part.parent,
            written,
            frames_name=frames_part.name,
            mcap_name=mcap_part.name,
            drive=config.drive,
        ) as outputs:
            rows = iter_masks(from_dir / FRAMES_PARQUET, network_sizes=source.network_sizes())
            for chunk in _chunks(rows):
                images = [None] * len(chunk)
                if mcap is not None:
                    images = [m.image for m in read_frame_messages(mcap, chunk)]
                    if any(image is None and stored.ok for stored, image in zip(chunk, images, strict=True)):
                        raise missing_frame(from_dir)
                for stored, image in zip(chunk, images, strict=True):
                    record = fused_again(stored, image, algorithms, config)
                    outputs.write(record)
                    counts[record.status] += 1
                progress.update(len(chunk))
        side = SideMessages.copied_from(mcap, old_run.get("side_topics") or {})
        files = merge_outputs(out_dir, [_whole(outputs, frames_part, mcap_part)], config, source.topics, side)
    except (OutputReadError, ReportsError) as exc:
        raise JobError(f"re-running fusion from {from_dir} failed: {exc}") from exc
    finally:
        progress.close()
        remove_parts(out_dir)  # done with, or what a failure left
    finished = datetime.now(UTC)
    info = run_record(
        out_dir=out_dir,
        config=config,
        inputs=[{"path": str((from_dir / FRAMES_PARQUET).resolve()), "kind": "file"}],
        topics=source.topics,
        checkpoints=checkpoints,
        libraries=library_versions(),
        device="none (fusion re-run from stored masks)",
        algorithms=made_by,
        started=started,
        finished=finished,
        status_counts=counts,
        timing={"whole_s": round(time.perf_counter() - t0, 3)},
        warnings=_warnings(source, config, algorithms),
        side_topics=side.counts,
        extra={
            "fusion_rule": fusion_rule,
            "fusion_rerun_from": str(from_dir.resolve()),
            "rerun": dict(settings),
            "original_run": old_run,
        },
    )
    try:
        files["run"] = write_run_json(out_dir / RUN_JSON, info)
        files["report"] = build_report(out_dir, config.reports)
    except ReportsError as exc:
        raise JobError(str(exc)) from exc
    return JobResult(
        out_dir, dict(counts), info["timing"]["whole_s"], files
    )  # one figure, as run.json has it
