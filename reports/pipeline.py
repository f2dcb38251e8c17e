"""The batch job: ingest → networks → post-processing and fusion → Parquet, MCAP, run.json and report.

Importable and usable from Python (``run_job(JobConfig(...))``); ``run_batch.py`` only parses arguments.
Decoding runs on ingest's background thread and writing on the outputs' writer thread, so both overlap
with the networks on the main thread. Every image message considered becomes exactly one row.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from inference import NetworkOutputs, NetworkRunner
from inference.errors import InferenceError
from ingest import Frame, IngestError, open_drive
from reports.assemble import fused_record
from reports.errors import ReportsError
from reports.job_config import JobConfig
from reports.outputs import DriveOutputs
from reports.progress import Progress
from reports.records import FrameRecord
from reports.report import build_report
from reports.run_info import build_run_info, describe_device, write_run_json

RUN_JSON = "run.json"


class JobError(Exception):
    """The job could not run (bad input, bad checkpoint, unwritable output): one sentence for the user."""


@dataclass(frozen=True, slots=True)
class JobResult:
    """What a finished job produced and how its frames ended."""

    out_dir: Path
    status_counts: dict[str, int]
    wall_s: float
    files: dict[str, Path]

    @property
    def total(self) -> int:
        return sum(self.status_counts.values())

    @property
    def ok(self) -> int:
        return self.status_counts.get("ok", 0)


def prepare_out_dir(out_dir: Path) -> None:
    """Create ``out_dir``; refuse one that already holds files, rather than overwrite a finished job."""
    if out_dir.exists() and not out_dir.is_dir():
        raise JobError(f"the output path {out_dir} exists and is not a directory")
    if out_dir.is_dir() and any(out_dir.iterdir()):
        raise JobError(f"the output directory {out_dir} is not empty; choose a new --out")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise JobError(f"cannot write to the output directory {out_dir}: {exc.strerror or exc}") from exc


def frame_record(frame: Frame, outputs: NetworkOutputs, config: JobConfig, wait_ms: float) -> FrameRecord:
    """Fuse one frame's network outputs and gather everything its row and MCAP messages need."""
    base = FrameRecord.from_frame(frame, timings_ms={"decode": wait_ms, **outputs.timings_ms})
    return fused_record(
        base,
        outputs.enet_road,
        outputs.lanenet_binary,
        outputs.lanenet_instances,
        outputs.cluster_capped,
        config,
    )


def process_batch(
    batch: Sequence[Frame], runner: NetworkRunner, config: JobConfig, wait_ms: float
) -> list[FrameRecord]:
    """One record per frame of ``batch``, in order: decoded frames go through the networks and fusion."""
    try:
        results = runner.run_frames(batch)
    except (InferenceError, RuntimeError, ValueError) as exc:
        error = f"the networks failed on this batch: {exc}"
        return [
            FrameRecord.from_frame(f).failed("inference_error", error) if f.ok else FrameRecord.from_frame(f)
            for f in batch
        ]
    records = []
    for result in results:
        if result.outputs is not None:
            records.append(frame_record(result.frame, result.outputs, config, wait_ms))
        elif result.frame.ok:
            records.append(FrameRecord.from_frame(result.frame).failed(result.status, result.error))
        else:
            records.append(FrameRecord.from_frame(result.frame))
    return records


def _timed_batches(batches: Iterator[list[Frame]]) -> Iterator[tuple[list[Frame], float]]:
    """Batches with the milliseconds per frame the consumer waited for each (decode not overlapped)."""
    while True:
        start = time.perf_counter()
        try:
            batch = next(batches)
        except StopIteration:
            return
        yield batch, (time.perf_counter() - start) * 1000.0 / max(len(batch), 1)


def run_job(config: JobConfig) -> JobResult:
    """Run the whole job; raises ``JobError`` with one sentence when it cannot run."""
    started = datetime.now(UTC)
    t0 = time.perf_counter()
    out_dir = Path(config.out_dir)
    try:
        drive = open_drive(list(config.inputs), config.ingest)
    except IngestError as exc:
        raise JobError(str(exc)) from exc
    with drive:
        try:
            runner = NetworkRunner(config.inference)
        except InferenceError as exc:  # a bad checkpoint, a missing device, a failed compile
            raise JobError(str(exc)) from exc
        prepare_out_dir(out_dir)
        progress = Progress(drive.count(), config.progress, config.log_every_s)
        for warning in drive.warnings:
            progress.log(f"warning: {warning}")
        counts: Counter[str] = Counter()
        try:
            with DriveOutputs(out_dir, config.reports) as outputs:
                for batch, wait_ms in _timed_batches(drive.batches()):
                    for record in process_batch(batch, runner, config, wait_ms):
                        outputs.write(record)
                        counts[record.status] += 1
                    progress.update(len(batch))
        except IngestError as exc:
            raise JobError(str(exc)) from exc
        except ReportsError as exc:
            raise JobError(f"writing the outputs in {out_dir} failed: {exc}") from exc
        except OSError as exc:
            raise JobError(f"writing the outputs in {out_dir} failed: {exc.strerror or exc}") from exc
        finally:
            progress.close()
        topics = list(drive.topics)
        warnings = list(drive.warnings)
    finished = datetime.now(UTC)
    info = build_run_info(
        inputs=config.inputs,
        topics=topics,
        settings=config.settings(),
        checkpoints=runner.checkpoints,
        device=describe_device(runner.device),
        started=started,
        finished=finished,
        status_counts=counts,
        extra={"warnings": warnings},
    )
    files = {"frames": out_dir / "frames.parquet", "mcap": out_dir / "annotated.mcap"}
    try:
        files["run"] = write_run_json(out_dir / RUN_JSON, info)
        files["report"] = build_report(out_dir, config.reports)
    except ReportsError as exc:
        raise JobError(str(exc)) from exc
    return JobResult(out_dir, dict(counts), time.perf_counter() - t0, files)
