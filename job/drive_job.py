"""One drive's batch job: ingest → networks → post-processing and fusion → Parquet, MCAP, run.json and report.

Importable and usable from Python (``run_job(JobConfig(...), resume=False)``); ``run_batch.py`` only
parses arguments. Decoding runs on ingest's background thread and writing on the outputs' writer
thread, so both overlap with the networks on the main thread. Every image message considered becomes
exactly one row.

The drive is processed in units of work (one topic of one input, ``unit_frames`` frames at a time, see
``ingest.Drive.units``), in order. Each finished unit lands atomically as two part files in
``DIR/.parts`` and an entry in ``DIR/progress.json``, and the merge into ``frames.parquet`` and
``annotated.mcap`` (``job.merge``) takes it in as it lands, so that after the last unit only its own
rows are left to merge; then ``run.json`` and the report are written, and the parts are removed. A
job killed at any moment is continued by ``resume=True``: the units that landed are kept (after a
check) and merged again, the one in flight is redone, and since an uninterrupted job goes through the
same parts and the same merge, the outputs are the same.

``run_job`` opens what a job needs (the drive, the networks, its identity and output directory) into
one ``DriveJob``, whose methods are the job's steps in order: ``run`` → each unit through its
``UnitProcessor`` (``job.units``) and ``land``ed → ``finish`` (merge, run.json, report). A fleet
(``job.fleet``) uses the same ``DriveJob`` for each drive, its units run by workers elsewhere and its
merge in a worker's process (``job.fleet_merge``).
"""

from __future__ import annotations

import contextlib
import importlib
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from inference.hardware import Placement
from inference.meta import ModelInfo
from inference.runner import NetworkRunner
from ingest import AccountingError, Drive, IngestError, WorkUnit, open_drive
from ingest.info import what_it_holds
from job import stop
from job.config import JobConfig
from job.identity import JobIdentity, identify_job
from job.lock import FolderLock
from job.manifest import JobManifest, UnitDone
from job.memory import give_back, use_system_allocator
from job.networks_loading import NetworksLoading
from job.progress import Progress
from job.result import JobError, JobResult, JobStopped
from job.timing import job_timing, parse_time
from job.units import UnitProcessor, decode_ahead, open_algorithms
from job.workdir import (
    check_new_out_dir,
    kept_unit_frames,
    land_unit,
    lock_out_dir,
    open_job,
    part_paths,
    remove_parts,
    starts_fresh,
    unlock_out_dir,
)

if TYPE_CHECKING:  # the merge's modules are imported when the merge opens (while the networks load)
    from job.finish import FinishOutputs, OutputsMerge
    from job.merge import Part, Slot
from reports.durable import is_disk_full
from reports.errors import ReportsError
from reports.layout import ANNOTATED_MCAP, FOXGLOVE_LAYOUT, FRAMES_PARQUET, REPORT_HTML, RUN_JSON
from reports.report import prepare_plotting, restamp_report
from reports.run_json import read_run_json, write_run_json


@dataclass
class DriveJob:
    """What one drive's job shares between its steps: settings, the open drive and its units, its
    identity, the output directory and its manifest, and the progress shown. ``processor`` (made by
    ``run`` once the networks are loaded) turns units into parts in this process; a fleet's drive has
    none (its units run on workers and ``land`` here)."""

    config: JobConfig
    drive: Drive
    identity: JobIdentity
    units: list[WorkUnit]
    manifest: JobManifest
    progress: Progress
    #: When the job's clock started (epoch s): the process's start for the command line.
    started_at: float
    processor: UnitProcessor | None = None
    #: The output directory's lock (``job.lock``), held until ``close``.
    lock: FolderLock | None = None
    #: The side topics' messages read and left out (``ingest.side_topics``), counted by the merge.
    side_topics: dict[str, Any] = field(default_factory=dict)
    #: The merge of the landed units into the outputs (``start_merge``), in this process.
    merge: OutputsMerge | None = None
    #: Seconds the merge took as units landed (before the finish).
    streamed_s: float = 0.0

    @property
    def out_dir(self) -> Path:
        return Path(self.config.out_dir)

    def close(self) -> None:
        """Release what the job holds: its networks and CPU stages, its merge (an unfinished one's files
        deleted: a resume merges again), its drive, its directory's lock."""
        if self.processor is not None:
            self.processor.close()
        if self.merge is not None:
            self.merge.abort()
            self.merge = None
        self.drive.close()
        if self.lock is not None:
            unlock_out_dir(self.lock)
            self.lock = None

    def _open_processor(self, networks: Callable[[], NetworkRunner], todo: Sequence[int]) -> UnitProcessor:
        """The units' processor, its first unit (``todo[0]``) decoding while ``networks()`` waits."""
        batch_size = int(self.identity.device["batch_size"])  # the networks' placement's
        ahead = decode_ahead(self.drive, self.units[todo[0]], batch_size) if todo else None
        try:
            runner = networks()
        except BaseException:
            if ahead is not None:
                ahead.close()
            raise
        callbacks = {"on_frames": self.progress.update, "on_warmed_up": self.warmed_up}
        return UnitProcessor(self.config, self.drive, runner, ahead=ahead, **callbacks)

    def _kept(self) -> str:
        return f"{self.manifest.landed} of {self.manifest.units_total} units of work are saved"

    # -- the steps ----------------------------------------------------------------------------------------

    def run(self, notes: Sequence[str], networks: Callable[[], NetworkRunner]) -> JobResult:
        """Process every unit not done yet, then finish; a job found complete is left as it is.
        ``networks`` waits for the job's networks: they load meanwhile (``NetworksLoading``), and the
        first unit's frames are decoded while they do, once the drive's side topics are read."""
        manifest, progress = self.manifest, self.progress
        if manifest.complete:
            progress.log(f"the job in {self.out_dir} is complete already; nothing was done")
            return self._result_of_complete()
        for note in notes:
            progress.log(note)
        open_warnings = [*self.config.warnings(self.drive.synthetic), *self.drive.warnings]
        for warning in open_warnings:
            progress.log(f"warning: {warning}")
        reused = manifest.landed
        if reused:
            progress.log(
                f"resuming the job in {self.out_dir}: {reused} of {len(self.units)} units of work "
                f"({manifest.rows()} frames) are done already"
            )
        manifest.begin_session(self.started_at)
        try:
            manifest.save(self.out_dir)
            self.start_merge()  # the side topics read before any frame's decode thread reads the drive
            todo = self.todo()
            self.processor = self._open_processor(networks, todo)
            manifest.units_begin()  # start-up until here: the networks' wait included
            for warning in self.processor.runner.warnings:
                progress.log(f"warning: {warning}")
                open_warnings.append(warning)
            for k, number in enumerate(todo):
                stop.check()
                then = self.units[todo[k + 1]] if k + 1 < len(todo) else None  # begun before this one lands
                self.land(self.processor.run_unit(number, self.units[number], self.out_dir, then=then))
            # The networks are released once the outputs are in place, not before (their teardown
            # holds the GIL): the finish's peak memory is theirs and the merge's, flat over the drive
            # (tests/test_job_memory.py).
            self.processor.close(networks=False)
            files = self.finish(open_warnings)
        except KeyboardInterrupt:
            self._save_quietly("interrupted")
            raise
        except JobError as exc:
            self._save_quietly(f"stopped: {exc}")
            raise
        except (IngestError, ReportsError, OSError, AccountingError) as exc:
            error = self._stopped(exc)
            self._save_quietly(f"stopped: {error}")
            raise error from exc
        finally:
            if self.processor is not None:
                self.processor.close()
        timing = job_timing(manifest.sessions, manifest.status_counts().get("ok", 0))
        return JobResult(  # its time run.json's: the terminal says what run.json and the report say
            self.out_dir,
            manifest.status_counts(),
            timing["whole_s"],
            files,
            len(self.units),
            reused,
            timing=timing,
        )

    def todo(self) -> list[int]:
        """The numbers of the units not done yet, in order."""
        return [n for n in range(len(self.units)) if n not in self.manifest.done]

    def land(self, done: UnitDone, save: bool = True) -> None:
        """A unit's parts and record are in place: it is listed in ``progress.json`` (saved before
        returning, or with ``save=False`` by the caller: a fleet's client saves once for the units that
        land together); then the merge takes it in (when it runs in this process)."""
        land_unit(self.out_dir, self.manifest, done, save)
        if self.merge is not None:
            t0 = time.perf_counter()
            self.merge.add(self.part(done.number))
            give_back()  # what the merge freed, back before the next unit: the peak stays flat
            spent = time.perf_counter() - t0
            self.streamed_s += spent
            session = self.manifest.sessions[-1]  # the merge as units land: the units' time
            session["processing_s"] = round(session.get("processing_s", 0.0) + spent, 3)

    def part(self, number: int) -> Part:
        """A landed unit and its files."""
        from job.merge import Part

        return Part(self.manifest.done[number], *part_paths(self.out_dir, number))

    def slots(self) -> list[Slot]:
        """Where each unit's rows go in the merge."""
        from job.merge import Slot

        return [Slot(n, u.source, u.topic, u.start) for n, u in enumerate(self.units)]

    def start_merge(self) -> None:
        """Open the merge of the outputs in this process and take in the units landed before (a resume's)."""
        from job.finish import OutputsMerge
        from job.side_messages import SideMessages

        side = SideMessages.from_drive(self.drive)
        self.side_topics = side.counts
        self.merge = OutputsMerge(self.out_dir, self.slots(), self.config, self.drive.topics, side)
        for number in sorted(self.manifest.done):
            self.merge.add(self.part(number))

    def warmed_up(self, frames: int) -> None:
        """The session's first batch is through the networks (``UnitProcessor``'s call)."""
        self.manifest.warmed_up(frames)
        prepare_plotting(len(self.drive.topics))  # while the networks run: the report is drawn sooner

    def finish(self, open_warnings: Sequence[str], outputs: FinishOutputs | None = None) -> dict[str, Path]:
        """End the merge, write ``run.json`` and the report, mark the job complete, remove the parts.

        ``outputs`` does the drive's own part of it where the merge runs (``finish_here``, in this
        process, by default; a fleet's runs it on a worker, ``job.fleet_merge``); this process keeps the
        bookkeeping: the session's times, the final ``run.json``, ``progress.json``."""
        out_dir, manifest = self.out_dir, self.manifest
        t0 = time.perf_counter()
        parts = [self.part(n) for n in range(manifest.units_total)]
        manifest.sessions[-1]["streamed_merge_s"] = round(self.streamed_s, 3)
        files, self.side_topics = (outputs or self.finish_here)(self._run_info(parts, open_warnings))
        try:
            manifest.sessions[-1]["finish_s"] = round(time.perf_counter() - t0, 3)
            manifest.end_session("complete")  # the report's time counted too
            final = self._run_info(parts, open_warnings)
            write_run_json(out_dir / RUN_JSON, final)
            restamp_report(out_dir, final)  # the report says what run.json says
        except BaseException:
            files["run"].unlink(missing_ok=True)  # only a finished job has a run.json
            raise
        manifest.complete = True
        manifest.save(out_dir)
        remove_parts(out_dir)
        return files

    def finish_here(self, info: dict[str, Any]) -> tuple[dict[str, Path], dict[str, Any]]:
        """The merge ended, ``run.json`` (``info``) and the report written, in this process."""
        if self.merge is None:  # every unit had landed when this process came to the drive
            self.start_merge()
        assert self.merge is not None
        from job.finish import finish_outputs

        merge, self.merge = self.merge, None
        return finish_outputs(merge, info, self.config.reports), self.side_topics

    # -- helpers of the steps -----------------------------------------------------------------------------

    def _run_info(self, parts: Sequence[Part], open_warnings: Sequence[str]) -> dict[str, Any]:
        counts: Counter[str] = Counter()
        for p in parts:
            counts.update(p.unit.status_counts)
        now = datetime.now(UTC)
        from job.finish import run_record

        return run_record(
            out_dir=self.out_dir,
            config=self.config,
            inputs=self.identity.inputs,
            topics=self.drive.topics,
            checkpoints=self.identity.checkpoints,
            libraries=self.identity.libraries,
            device=self.identity.device,
            algorithms=self.identity.algorithms,
            started=parse_time(self.manifest.first_started, now),
            finished=now,
            status_counts=counts,
            timing=job_timing(self.manifest.sessions, counts.get("ok", 0), now),
            warnings=[*open_warnings, *(w for p in parts for w in p.unit.warnings)],
            side_topics=self.side_topics,
            extra={
                "fusion_rule": self.identity.fusion_rule,
                "cluster_capped": sum(p.unit.cluster_capped for p in parts),
                "units": {"total": self.manifest.units_total, "unit_frames": self.config.unit_frames},
                "sessions": self.manifest.sessions,
            },
        )

    def _stopped(self, exc: BaseException) -> JobError:
        """The one sentence for an error that stopped a running job, saying what is kept and what to do."""
        out_dir = self.out_dir
        if isinstance(exc, AccountingError):
            return JobError(f"the job stopped because {exc}; this is a bug, please report it")
        if is_disk_full(exc):
            return JobStopped(
                f"the disk holding {out_dir} is full ({self._kept()}); free some space and rerun with "
                "--resume to continue"
            )
        if isinstance(exc, IngestError):
            why = str(exc).rstrip(".")
            return JobStopped(f"{why} ({self._kept()}); rerun with --resume once it is fixed")
        detail = str(exc) if isinstance(exc, ReportsError) else (getattr(exc, "strerror", None) or str(exc))
        return JobStopped(
            f"writing the outputs in {out_dir} failed: {detail} ({self._kept()}); rerun with --resume once "
            "it is fixed"
        )

    def _save_quietly(self, outcome: str) -> None:
        """Record how the session ended, if the disk lets us (it may be why we stop)."""
        self.manifest.end_session(outcome)
        with contextlib.suppress(OSError):
            self.manifest.save(self.out_dir)

    def _result_of_complete(self) -> JobResult:
        out_dir = self.out_dir
        try:
            remove_parts(out_dir)  # a job killed while it removed them
        except OSError as exc:
            raise JobError(f"cannot remove the parts left in {out_dir}: {exc.strerror or exc}") from exc
        names = {
            "frames": FRAMES_PARQUET,
            "mcap": ANNOTATED_MCAP,
            "layout": FOXGLOVE_LAYOUT,
            "run": RUN_JSON,
            "report": REPORT_HTML,
        }
        files = {key: out_dir / name for key, name in names.items() if (out_dir / name).exists()}
        try:
            read_run_json(files["run"])
        except ReportsError as exc:
            raise JobError(f"the job in {out_dir} is marked complete but {exc}; choose a new --out") from exc
        n = self.manifest.units_total
        wall = time.time() - self.started_at
        return JobResult(out_dir, self.manifest.status_counts(), wall, files, n, n, already_complete=True)


def prepare_drive_job(
    config: JobConfig,
    drive: Drive,
    models: Mapping[str, ModelInfo],
    placement: Placement,
    *,
    resume: bool,
    started_at: float,
    leave_out: Path | None = None,
) -> tuple[DriveJob, list[str]]:
    """The ``DriveJob`` of an open drive, its output directory opened (a new one, or the job in it to
    resume, checked against its fingerprint), and what the user should be told about it. ``leave_out``:
    the folder of every output of the run (a fleet's; default the job's own), never part of an input."""
    out_dir = Path(config.out_dir)
    kept: list[str] = []
    if resume:
        unit_frames, kept = kept_unit_frames(out_dir, config.unit_frames)
        config = replace(config, unit_frames=unit_frames)
    units = drive.units(config.unit_frames)
    try:
        identity = identify_job(config, models, placement, leave_out=leave_out)
    except OSError as exc:
        raise JobError(f"cannot read the inputs to identify the job: {exc.strerror or exc}") from exc
    try:
        manifest, notes = open_job(out_dir, identity.fingerprint(config), units, resume)
    except OSError as exc:  # clearing what a killed job left: permissions changed since?
        raise JobError(f"cannot prepare the output directory {out_dir}: {exc.strerror or exc}") from exc
    todo = [] if manifest.complete else [n for n in range(len(units)) if n not in manifest.done]
    progress = Progress(sum(drive.count(units[n]) for n in todo), config.progress, config.log_every_s)
    return DriveJob(config, drive, identity, units, manifest, progress, started_at), [*kept, *notes]


def open_drive_job(
    config: JobConfig,
    networks: Callable[[], tuple[Mapping[str, ModelInfo], Placement]],
    *,
    resume: bool,
    started_at: float,
    leave_out: Path | None = None,
    what: str = "output directory",
) -> tuple[DriveJob, list[str]]:
    """A drive's job, opened, the one way a single job and a fleet's drive are: its inputs (one sentence
    when they cannot be read or select no frame), its output directory locked for the job's life and
    checked (new, or the job in it to resume), its algorithms made, its networks' (``networks()``,
    called once the rest checks out: a single job loads them there) and its fingerprint. ``DriveJob.close``
    releases what it holds; on any failure it is released here."""
    out_dir = Path(config.out_dir)
    try:
        drive = open_drive(list(config.inputs), config.ingest)
    except IngestError as exc:
        raise JobError(str(exc) + _fleet_hint(config.inputs)) from exc
    except (OSError, ValueError) as exc:  # a path the system refuses (too long, a NUL byte)
        raise JobError(f"its inputs cannot be opened: {exc}") from exc
    lock = None
    try:
        if drive.count() == 0:  # before anything is written
            raise JobError(
                f"the selection holds no frame: {what_it_holds(drive)} (--start and --end are seconds "
                "from its start; --topic picks among those topics); nothing was written"
            )
        lock = lock_out_dir(out_dir, what)  # one process per --out, for the job's life
        if resume:
            starts_fresh(out_dir)  # refuses a folder of other files now, before the networks load
        else:
            check_new_out_dir(out_dir)
        open_algorithms(config)  # a plug-in that does not load: said now, before the networks load
        models, placement = networks()
        job, notes = prepare_drive_job(
            config, drive, models, placement, resume=resume, started_at=started_at, leave_out=leave_out
        )
    except BaseException:
        drive.close()
        if lock is not None:
            unlock_out_dir(lock)
        raise
    job.lock = lock
    return job, notes


def _fleet_hint(inputs: Sequence[Path]) -> str:
    """What to add when an input that is not a drive is a folder of drives: ``--fleet`` takes those."""
    from job.fleet_drives import FleetDrivesError, find_drives

    for path in inputs:
        if not Path(path).is_dir():
            continue
        try:
            drives, _ = find_drives(path)
        except (FleetDrivesError, OSError):
            continue
        if len(drives) > 1:
            names = ", ".join(d.name for d in drives[:3]) + (" …" if len(drives) > 3 else "")
            return f" It is a folder of {len(drives)} drives ({names}): --fleet {path} processes each."
    return ""


def run_job(
    config: JobConfig,
    *,
    resume: bool = False,
    started_at: float | None = None,
    loading: NetworksLoading | None = None,
) -> JobResult:
    """Run the whole job (or continue it, with ``resume``); raises ``JobError`` with one sentence when it
    cannot run, and ``JobStopped`` when it stopped part way and can be resumed.

    ``started_at`` (epoch s, default now) is when the job's clock starts: the command line passes its
    process's start, so that run.json's whole-job figures include start-up. ``loading``: the job's
    networks, if its caller began loading them (``NetworksLoading.start_early``); the job closes it."""
    started_at = time.time() if started_at is None else started_at
    use_system_allocator()
    loading = loading or NetworksLoading(config)  # compiled on a thread while the job gets ready
    try:
        job, notes = open_drive_job(config, loading.describe, resume=resume, started_at=started_at)
    except BaseException:
        loading.close()
        raise
    try:
        importlib.import_module("job.finish")  # the merge's modules, imported while the networks load

        return job.run(notes, loading.runner)
    finally:
        loading.close()
        job.progress.close()
        job.close()
