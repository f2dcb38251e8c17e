"""Re-run fusion from a finished job's outputs alone, without the networks.

The stored ENet road masks and LaneNet instance maps of ``FROM_DIR/frames.parquet`` go through
post-processing and fusion again under new settings (another rule, lane limit, output size...); the input
frames for the new MCAP come from ``FROM_DIR/annotated.mcap``. Failed rows are carried over as they were.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Iterator
from datetime import UTC, datetime
from itertools import islice
from pathlib import Path

import numpy as np

from reports.assemble import fused_record
from reports.errors import OutputReadError, ReportsError
from reports.job_config import JobConfig
from reports.job_dir import prepare_out_dir
from reports.job_result import JobError, JobResult
from reports.outputs import ANNOTATED_MCAP, FRAMES_PARQUET, DriveOutputs
from reports.parquet_reader import StoredMasks, iter_masks, open_frames
from reports.pipeline import RUN_JSON
from reports.progress import Progress
from reports.records import FrameRecord
from reports.report import build_report
from reports.report_data import SampleChoice
from reports.run_info import build_run_info, read_run_json, write_run_json
from reports.samples import read_frame_messages

_CHUNK = 64


def _chunks(rows: Iterator[StoredMasks]) -> Iterator[list[StoredMasks]]:
    while chunk := list(islice(rows, _CHUNK)):
        yield chunk


def refused_record(stored: StoredMasks, image: np.ndarray | None, config: JobConfig) -> FrameRecord:
    """The row again, with post-processing and fusion re-run on its stored masks."""
    base = FrameRecord(
        source=stored.source,
        topic=stored.topic,
        frame_index=stored.frame_index,
        stamp_ns=stored.stamp_ns,
        log_time_ns=stored.log_time_ns,
        width=stored.width,
        height=stored.height,
        encoding=stored.encoding,
        status=stored.status,
        error=stored.error,
        image=image,
    )
    if stored.status != "ok":
        return base
    return fused_record(
        base,
        stored.enet_road,
        stored.lanenet_binary,
        stored.lanenet_instances,
        bool(stored.cluster_capped),
        config,
    )


def refuse_job(from_dir: Path, config: JobConfig) -> JobResult:
    """Write ``config.out_dir`` from ``from_dir``'s stored masks under ``config``'s post-processing and
    fusion settings; raises ``JobError`` with one sentence when it cannot."""
    started = datetime.now(UTC)
    t0 = time.perf_counter()
    from_dir, out_dir = Path(from_dir), Path(config.out_dir)
    try:
        total = open_frames(from_dir / FRAMES_PARQUET).metadata.num_rows
        old_run = read_run_json(from_dir / RUN_JSON) if (from_dir / RUN_JSON).exists() else {}
    except OutputReadError as exc:
        raise JobError(f"cannot re-run fusion from {from_dir}: {exc}") from exc
    if from_dir.resolve() == out_dir.resolve():
        raise JobError("--refuse needs a new --out directory; it never overwrites the job it reads")
    prepare_out_dir(out_dir)
    mcap = from_dir / ANNOTATED_MCAP
    progress = Progress(total, config.progress, config.log_every_s)
    counts: Counter[str] = Counter()
    try:
        with DriveOutputs(out_dir, config.reports) as outputs:
            for chunk in _chunks(iter_masks(from_dir / FRAMES_PARQUET)):
                images = [None] * len(chunk)
                if mcap.exists():
                    choices = [
                        SampleChoice(i, s.source, s.topic, s.frame_index, s.stamp_ns, s.log_time_ns, "", "")
                        for i, s in enumerate(chunk)
                    ]
                    images = [m.image for m in read_frame_messages(mcap, choices)]
                for stored, image in zip(chunk, images, strict=True):
                    record = refused_record(stored, image, config)
                    outputs.write(record)
                    counts[record.status] += 1
                progress.update(len(chunk))
    except (OutputReadError, ReportsError) as exc:
        raise JobError(f"re-running fusion from {from_dir} failed: {exc}") from exc
    finally:
        progress.close()
    info = build_run_info(
        inputs=[from_dir / FRAMES_PARQUET],
        topics=old_run.get("topics", []),
        settings=config.settings(),
        checkpoints={},
        device="none (fusion re-run from stored masks)",
        started=started,
        finished=datetime.now(UTC),
        status_counts=counts,
        extra={"refused_from": str(from_dir), "original_run": old_run},
    )
    files = {"frames": out_dir / FRAMES_PARQUET, "mcap": out_dir / ANNOTATED_MCAP}
    try:
        files["run"] = write_run_json(out_dir / RUN_JSON, info)
        files["report"] = build_report(out_dir, config.reports)
    except ReportsError as exc:
        raise JobError(str(exc)) from exc
    return JobResult(out_dir, dict(counts), time.perf_counter() - t0, files)
