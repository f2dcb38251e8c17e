"""The batch job: ingest → networks → post-processing and fusion → Parquet, MCAP, run.json and report.

Importable and usable from Python (``run_job(JobConfig(...), resume=False)``); ``run_batch.py`` only
parses arguments. Decoding runs on ingest's background thread and writing on the outputs' writer
thread, so both overlap with the networks on the main thread. Every image message considered becomes
exactly one row.

The drive is processed in units of work (one topic of one input, ``unit_frames`` frames at a time, see
``ingest.Drive.units``), in order. Each finished unit lands atomically as two part files in
``DIR/.parts`` and an entry in ``DIR/progress.json``; at the end the parts are merged into
``frames.parquet`` and ``annotated.mcap`` (``reports.merge``), ``run.json`` and the report are
written, and the parts are removed. A job killed at any moment is continued by ``resume=True``: the
units that landed are kept (after a check), the one in flight is redone, and since an uninterrupted
job goes through the same parts and the same merge, the outputs are the same.
"""

from __future__ import annotations

import contextlib
import shutil
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from inference import NetworkOutputs, NetworkRunner
from inference.errors import InferenceError
from ingest import Drive, Frame, IngestError, WorkUnit, open_drive
from ingest.prefetch import prefetch_batches
from reports.accounting import AccountingError, account_frames
from reports.assemble import fused_record
from reports.durable import is_disk_full
from reports.errors import ReportsError
from reports.fingerprint import job_fingerprint
from reports.job_config import JobConfig
from reports.job_dir import check_new_out_dir, open_job, starts_fresh
from reports.job_result import JobError, JobResult, JobStopped
from reports.manifest import JobManifest, UnitDone
from reports.merge import Part, merge_annotated, merge_frames
from reports.outputs import ANNOTATED_MCAP, FRAMES_PARQUET, DriveOutputs
from reports.parts import (
    part_names,
    part_paths,
    parts_dir,
    remove_parts,
)
from reports.progress import Progress
from reports.records import FrameRecord
from reports.report import build_report
from reports.run_info import build_run_info, describe_device, read_run_json, write_run_json

RUN_JSON = "run.json"


# -- frames ---------------------------------------------------------------------------------------------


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


def unit_batches(drive: Drive, unit: WorkUnit, config: JobConfig) -> Iterator[list[Frame]]:
    """The unit's frames, every selected message exactly once (``account_frames``), decoded ahead."""
    every = config.ingest.every

    def frames() -> Iterator[Frame]:
        record_time = lambda i: drive.record_time_ns(unit.source, unit.topic, i)  # noqa: E731
        return account_frames(drive.frames(unit), unit, every, record_time)

    return prefetch_batches(frames, config.ingest.batch_size, config.ingest.prefetch_batches)


def run_unit(
    number: int,
    unit: WorkUnit,
    drive: Drive,
    runner: NetworkRunner,
    config: JobConfig,
    out_dir: Path,
    progress: Progress,
) -> UnitDone:
    """Process one unit into its two part files (renamed into place when complete) and describe it.

    On any failure the unit's unfinished files are deleted and the error raised."""
    frames_name, mcap_name = part_names(number)
    warnings_before = list(drive.warnings)
    outputs = DriveOutputs(parts_dir(out_dir), config.reports, frames_name=frames_name, mcap_name=mcap_name)
    batches = unit_batches(drive, unit, config)
    try:
        with contextlib.closing(batches):  # stops the decode thread on any way out
            for batch, wait_ms in _timed_batches(batches):
                for record in process_batch(batch, runner, config, wait_ms):
                    outputs.write(record)
                progress.update(len(batch))
        outputs.close()
    except BaseException:
        outputs.discard()
        raise
    frames_path, mcap_path = part_paths(out_dir, number)
    return UnitDone(
        number=number,
        source=unit.source,
        topic=unit.topic,
        start=unit.start,
        stop=unit.stop,
        rows=sum(outputs.status_counts.values()),
        status_counts=dict(outputs.status_counts),
        cluster_capped=outputs.cluster_capped,
        messages=outputs.message_count,
        time_range=outputs.time_range,
        parquet_bytes=frames_path.stat().st_size,
        mcap_bytes=mcap_path.stat().st_size,
        warnings=tuple(w for w in drive.warnings if w not in warnings_before),
    )


# -- failures -------------------------------------------------------------------------------------------


def _kept(manifest: JobManifest) -> str:
    return f"{len(manifest.done)} of {manifest.units_total} units of work are saved"


def stopped(exc: BaseException, out_dir: Path, manifest: JobManifest) -> JobError:
    """The one sentence for an error that stopped a running job, saying what is kept and what to do."""
    if isinstance(exc, AccountingError):
        return JobError(f"the job stopped because {exc}; this is a bug, please report it")
    if is_disk_full(exc):
        return JobStopped(
            f"the disk holding {out_dir} is full ({_kept(manifest)}); free some space and rerun with "
            "--resume to continue"
        )
    if isinstance(exc, IngestError):
        return JobStopped(f"{str(exc).rstrip('.')} ({_kept(manifest)}); rerun with --resume once it is fixed")
    detail = str(exc) if isinstance(exc, ReportsError) else (getattr(exc, "strerror", None) or str(exc))
    return JobStopped(
        f"writing the outputs in {out_dir} failed: {detail} ({_kept(manifest)}); rerun with --resume once "
        "it is fixed"
    )


def _save_quietly(manifest: JobManifest, out_dir: Path, outcome: str) -> None:
    """Record how the session ended, if the disk lets us (it may be why we stop)."""
    manifest.end_session(outcome)
    with contextlib.suppress(OSError):
        manifest.save(out_dir)


# -- the end: merge, run.json, report -------------------------------------------------------------------


def _check_room(out_dir: Path, parts: Sequence[Part], manifest: JobManifest) -> None:
    """Refuse to start a merge that cannot fit: it writes about as many bytes as the parts hold."""
    need = sum(p.unit.parquet_bytes + p.unit.mcap_bytes for p in parts)
    free = shutil.disk_usage(out_dir).free
    if free < need:
        raise JobStopped(
            f"the disk holding {out_dir} is full: merging the parts needs about {need / 1e6:.1f} MB and "
            f"{free / 1e6:.1f} MB are free ({_kept(manifest)}); free some space and rerun with --resume "
            "to continue"
        )


def _parse_time(text: str | None, default: datetime) -> datetime:
    try:
        return datetime.fromisoformat(text) if text else default
    except ValueError:
        return default


def _active_s(sessions: Sequence[dict[str, Any]]) -> float:
    """Seconds the job ran, over its sessions (a killed session counts to its last landed unit)."""
    total = 0.0
    for s in sessions:
        start = _parse_time(s.get("started"), datetime.now(UTC))
        end = _parse_time(s.get("ended") or s.get("updated"), start)
        total += max((end - start).total_seconds(), 0.0)
    return total


def _unique(items: Sequence[str]) -> list[str]:
    return list(dict.fromkeys(items))


def finish_job(
    out_dir: Path,
    manifest: JobManifest,
    config: JobConfig,
    runner: NetworkRunner,
    device: dict[str, Any],
    topics: Sequence[str],
    open_warnings: Sequence[str],
) -> dict[str, Path]:
    """Merge the parts, write ``run.json`` and the report, mark the job complete, remove the parts."""
    parts = []
    for n in range(manifest.units_total):
        frames_path, mcap_path = part_paths(out_dir, n)
        parts.append(Part(manifest.done[n], frames_path, mcap_path))
    _check_room(out_dir, parts, manifest)
    files = {"frames": out_dir / FRAMES_PARQUET, "mcap": out_dir / ANNOTATED_MCAP}
    rows = merge_frames(parts, files["frames"], config.reports)
    messages = merge_annotated(parts, files["mcap"], config.reports)
    if rows != manifest.rows() or messages != sum(p.unit.messages for p in parts):
        raise JobError(
            f"merging the parts in {out_dir} gave {rows} rows and {messages} messages where the units "
            "recorded other counts; this is a bug, please report it"
        )
    counts: Counter[str] = Counter()
    for p in parts:
        counts.update(p.unit.status_counts)
    manifest.end_session("complete")
    now = datetime.now(UTC)
    active = _active_s(manifest.sessions)
    ok, total = counts.get("ok", 0), sum(counts.values())
    info = build_run_info(
        inputs=config.inputs,
        topics=topics,
        settings=config.settings(),
        checkpoints=runner.checkpoints,
        device=device,
        started=_parse_time(manifest.first_started, now),
        finished=now,
        status_counts=counts,
        extra={
            "warnings": _unique([*open_warnings, *(w for p in parts for w in p.unit.warnings)]),
            "cluster_capped": sum(p.unit.cluster_capped for p in parts),
            "units": {"total": manifest.units_total, "unit_frames": config.unit_frames},
            "sessions": manifest.sessions,
            "active_s": round(active, 3),
            "frames_per_s": round(ok / active, 3) if active > 0 else None,
            "frames_considered_per_s": round(total / active, 3) if active > 0 else None,
        },
    )
    for name, loaded in (("enet", runner.enet), ("lanenet", runner.lanenet)):
        info["checkpoints"][name]["named_format"] = loaded.meta.source_format  # e.g. roadconf/v1
    files["run"] = write_run_json(out_dir / RUN_JSON, info)
    try:
        files["report"] = build_report(out_dir, config.reports)
    except BaseException:
        files["run"].unlink(missing_ok=True)  # only a finished job has a run.json
        raise
    manifest.complete = True
    manifest.save(out_dir)
    remove_parts(out_dir)
    return files


def _result_of_complete(out_dir: Path, manifest: JobManifest, t0: float) -> JobResult:
    try:
        remove_parts(out_dir)  # a job killed while it removed them
    except OSError as exc:
        raise JobError(f"cannot remove the parts left in {out_dir}: {exc.strerror or exc}") from exc
    files = {"frames": out_dir / FRAMES_PARQUET, "mcap": out_dir / ANNOTATED_MCAP, "run": out_dir / RUN_JSON}
    try:
        read_run_json(files["run"])
    except ReportsError as exc:
        raise JobError(f"the job in {out_dir} is marked complete but {exc}; choose a new --out") from exc
    files["report"] = out_dir / "report.html"
    n = manifest.units_total
    return JobResult(out_dir, _counts(manifest), time.perf_counter() - t0, files, n, n, already_complete=True)


# -- the job --------------------------------------------------------------------------------------------


def describe_job_device(runner: NetworkRunner) -> tuple[dict[str, Any], dict[str, Any]]:
    """The device as ``run.json`` gives it, and the part of it the outputs depend on (fingerprint)."""
    run = describe_device(runner.device)
    return run, {"name": runner.device, "half": runner.half, "gpu": run.get("gpu"), "threads": runner.threads}


def _counts(manifest: JobManifest) -> dict[str, int]:
    counts: Counter[str] = Counter()
    for unit in manifest.done.values():
        counts.update(unit.status_counts)
    return dict(counts)


def run_job(config: JobConfig, *, resume: bool = False) -> JobResult:
    """Run the whole job (or continue it, with ``resume``); raises ``JobError`` with one sentence when it
    cannot run, and ``JobStopped`` when it stopped part way and can be resumed."""
    t0 = time.perf_counter()
    out_dir = Path(config.out_dir)
    try:
        drive = open_drive(list(config.inputs), config.ingest)
    except IngestError as exc:
        raise JobError(str(exc)) from exc
    with drive:
        if resume:
            starts_fresh(out_dir)  # refuses a folder of other files now, before the networks load
        else:
            check_new_out_dir(out_dir)
        try:
            runner = NetworkRunner(config.inference)
        except InferenceError as exc:  # a bad checkpoint, a missing device, a failed compile
            raise JobError(str(exc)) from exc
        units = drive.units(config.unit_frames)
        run_device, fingerprint_device = describe_job_device(runner)
        try:
            fingerprint = job_fingerprint(config, runner.checkpoints, fingerprint_device)
        except (OSError, ReportsError) as exc:
            raise JobError(f"cannot read the inputs and checkpoints to identify the job: {exc}") from exc
        try:
            manifest, notes = open_job(out_dir, fingerprint, units, resume)
        except OSError as exc:  # clearing what a killed job left: permissions changed since?
            raise JobError(f"cannot prepare the output directory {out_dir}: {exc.strerror or exc}") from exc
        todo = [n for n in range(len(units)) if n not in manifest.done]
        progress = Progress(sum(drive.count(units[n]) for n in todo), config.progress, config.log_every_s)
        try:
            if manifest.complete:
                progress.log(f"the job in {out_dir} is complete already; nothing was done")
                return _result_of_complete(out_dir, manifest, t0)
            for note in notes:
                progress.log(note)
            open_warnings = list(drive.warnings)
            for warning in open_warnings:
                progress.log(f"warning: {warning}")
            reused = len(manifest.done)
            if reused:
                progress.log(
                    f"resuming the job in {out_dir}: {reused} of {len(units)} units of work "
                    f"({manifest.rows()} frames) are done already"
                )
            manifest.begin_session()
            try:
                manifest.save(out_dir)
                for number in todo:
                    manifest.done[number] = run_unit(
                        number, units[number], drive, runner, config, out_dir, progress
                    )
                    manifest.sessions[-1]["updated"] = datetime.now(UTC).isoformat()
                    manifest.save(out_dir)
                files = finish_job(
                    out_dir, manifest, config, runner, run_device, list(drive.topics), open_warnings
                )
            except KeyboardInterrupt:
                _save_quietly(manifest, out_dir, "interrupted")
                raise
            except JobError as exc:
                _save_quietly(manifest, out_dir, f"stopped: {exc}")
                raise
            except (IngestError, ReportsError, OSError, AccountingError) as exc:
                error = stopped(exc, out_dir, manifest)
                _save_quietly(manifest, out_dir, f"stopped: {error}")
                raise error from exc
        finally:
            progress.close()
    return JobResult(out_dir, _counts(manifest), time.perf_counter() - t0, files, len(units), reused)
