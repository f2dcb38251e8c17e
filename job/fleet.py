"""A fleet of drives on a Dask cluster: every drive's units of work spread over the workers, each drive
merged as soon as its last unit lands.

Built on Dask's own futures (``distributed.Client.submit``) and actors, not joblib: a drive's merge
takes each unit in as it lands, which needs each result as it completes rather than all of them in
order, and a unit that fails must stop only its drive. The client (this process) holds every drive's
``DriveJob`` and keeps only the bookkeeping: it opens the drives, lists their units, keeps their
``progress.json`` and the fleet's tables. The workers run the units into the drives' part files
(``job.fleet_worker``) and each drive's merge, run.json and report, in an actor per drive
(``job.fleet_merge``), so the workers and the client must see the inputs and the fleet's folder at the
same paths (a shared file system).
A worker killed mid-unit costs only that unit: Dask runs it again elsewhere. The whole fleet killed
and rerun with ``resume`` redoes only the units that had not landed. A drive that cannot be read gets
its row in ``drives.parquet`` with the one sentence why; the others complete. The cluster itself, local
or joined, is ``job.cluster``'s.
"""

from __future__ import annotations

import contextlib
import queue
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from common.settings import named
from inference.config import naming_weights_env
from inference.errors import InferenceError
from inference.hardware import Placement
from inference.meta import ENET, LANENET, ModelInfo
from inference.runtimes import describe_network
from ingest import IngestError
from job import stop
from job.cluster import Cluster, FleetError
from job.drive_job import DriveJob, open_drive_job
from job.fleet_config import FleetConfig
from job.fleet_drives import FleetDrive, FleetDrivesError, find_drives
from job.fleet_merge import MERGE_ERRORS, RemoteMerge
from job.fleet_worker import run_unit_task
from job.identity import difference, output_settings
from job.memory import use_system_allocator
from job.progress import Progress
from job.result import JobError, JobStopped
from job.units import open_algorithms
from job.workdir import check_new_out_dir, lock_out_dir, remove_parts, remove_temporaries, unlock_out_dir
from reports.durable import is_disk_full
from reports.errors import ReportsError
from reports.fleet_outputs import (
    COMPLETE,
    FAILED,
    STOPPED,
    drive_row,
    failed_row,
    write_drives,
    write_fleet_page,
)
from reports.layout import DRIVES_PARQUET, FLEET_HTML, FLEET_JSON, RUN_JSON
from reports.run_json import json_safe, read_run_json, write_run_json

#: Seconds of waiting with nothing landed before the fleet says why (a cluster with no workers).
WAIT_NOTE_S = 30.0


def _sentence(exc: BaseException) -> str:
    """An error as one line: its message's first line, else its type's name."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


@dataclass
class FleetResult:
    """How a fleet ended: a row per drive (``drives.parquet``'s), its files and time."""

    out_dir: Path
    rows: list[dict[str, Any]]
    files: dict[str, Path]
    wall_s: float
    cluster: dict[str, Any] = field(default_factory=dict)
    #: Every drive was complete before this run, which did nothing (``wall_s``: the fleet's own time).
    already_complete: bool = False

    @property
    def failed(self) -> list[dict[str, Any]]:
        """The drives that did not complete (failed or stopped)."""
        return [r for r in self.rows if r["outcome"] != COMPLETE]

    @property
    def stopped(self) -> list[dict[str, Any]]:
        """The drives that stopped part way (an input changed): ``--resume`` continues them."""
        return [r for r in self.rows if r["outcome"] == STOPPED]


#: Most units listed with one save of their drive's ``progress.json`` (those that landed together).
LAND_AT_ONCE = 64


class _Fleet:
    """The client's side of a fleet run (see the module docstring)."""

    def __init__(self, config: FleetConfig, cluster: Cluster, resume: bool, started_at: float) -> None:
        self.config, self.cluster, self.resume, self.started_at = config, cluster, resume, started_at
        self.base = replace(
            config.job,
            inference=replace(config.job.inference, threads=cluster.threads),
            progress="quiet",
        )
        self.placement = Placement.resolve(self.base.inference)
        self.rows: dict[str, dict[str, Any]] = {}
        self.jobs: dict[str, DriveJob] = {}
        self.merges: dict[str, RemoteMerge] = {}  # each open drive's merge, on a worker
        self.total_drives = 0

    def models(self) -> dict[str, ModelInfo]:
        inference = self.base.inference
        try:
            return {
                ENET: describe_network(inference.enet_weights, ENET, self.placement),
                LANENET: describe_network(inference.lanenet_weights, LANENET, self.placement),
            }
        except InferenceError as exc:
            raise FleetError(naming_weights_env(str(exc), inference)) from exc

    def open(self, drive: FleetDrive, models: Mapping[str, ModelInfo]) -> None:
        """Open a drive's job (``job.drive_job.open_drive_job``, as a single job's), or give it its row:
        failed (unreadable, or not a drive at all), or complete already. Whatever goes wrong in one
        drive is that drive's row."""
        inputs = [str(p) for p in drive.inputs]
        if drive.problem:
            self.rows[drive.name] = failed_row(drive.name, inputs, drive.problem)
            return
        out = self.config.out_dir / drive.name
        config = replace(self.base, inputs=drive.inputs, out_dir=out, drive=drive.name)
        try:
            job, _ = open_drive_job(
                config,
                lambda: (models, self.placement),
                resume=self.resume,
                started_at=self.started_at,
                leave_out=self.config.out_dir,
                what="drive's output directory",
            )
        except Exception as exc:
            self.rows[drive.name] = failed_row(drive.name, inputs, _sentence(exc))
            return
        try:
            if job.manifest.complete:
                remove_parts(job.out_dir)  # a fleet killed after the drive's merge, before it removed them
                self.rows[drive.name] = self._row(job)
            else:
                job.manifest.begin_session(self.started_at)
                job.manifest.save(job.out_dir)
                merge = RemoteMerge(self.cluster.client, job.config, job.slots(), job.drive.topics)
                self.merges[drive.name] = merge
                for number in sorted(job.manifest.done):  # what landed before a kill
                    merge.add(job.manifest.done[number])
        except Exception as exc:
            self.rows[drive.name] = failed_row(drive.name, inputs, _sentence(exc))
        if drive.name in self.rows:
            job.close()
            merge = self.merges.pop(drive.name, None)
            if merge is not None:
                merge.abort()
            return
        self.jobs[drive.name] = job

    def _row(self, job: DriveJob, frames: dict[str, Any] | None = None) -> dict[str, Any]:
        """A complete drive's row; ``frames``: its figures, as its merge gave them (else read here)."""
        name = job.config.drive_name
        run = read_run_json(job.out_dir / RUN_JSON)  # its whole time: from the fleet's start
        wall = float(run.get("timing", {}).get("whole_s") or run.get("wall_s") or 0.0)
        return drive_row(
            name,
            [str(p) for p in job.config.inputs],
            job.out_dir,
            units=len(job.units),
            wall_s=wall,
            fleet_dir=self.config.out_dir,
            frames=frames,
        )

    def fail(self, name: str, why: str, outcome: str = FAILED) -> None:
        """End a drive's part in the fleet: ``failed``, or ``stopped`` (resumable)."""
        job = self.jobs.pop(name)
        merge = self.merges.pop(name, None)
        if merge is not None:
            merge.abort()
        job.manifest.end_session(f"stopped: {why}")
        with contextlib.suppress(OSError):
            job.manifest.save(job.out_dir)
        job.close()
        self.rows[name] = failed_row(
            name, [str(p) for p in job.config.inputs], why, units=len(job.units), outcome=outcome
        )

    def _failed_writing(self, name: str, exc: BaseException, why: str) -> None:
        """A drive whose outputs could not be written: stopped (resumable) on a full disk, as a single
        job, failed with ``why`` otherwise."""
        if is_disk_full(exc):
            self.fail(name, str(self.jobs[name]._stopped(exc)), STOPPED)
        else:
            self.fail(name, why)

    def run(self, progress: Progress) -> None:
        futures = {}
        landed: queue.Queue[Any] = queue.Queue()  # futures as they finish, whatever client made them
        for priority, (name, job) in enumerate(self.jobs.items()):
            for number in job.todo():
                future = self.cluster.client.submit(
                    run_unit_task,
                    job.config,
                    number,
                    job.units[number],
                    job.identity.inputs,
                    key=f"roadconf-{name}-unit{number:05d}-{int(self.started_at * 1000)}",
                    retries=2,
                    priority=-priority,
                    pure=False,
                )
                futures[future] = (name, number)
        for name, job in list(self.jobs.items()):
            if not job.todo():  # every unit landed before a kill: merge now
                self.finish(name)
        for future in futures:
            future.add_done_callback(landed.put)
        pending = set(futures)
        while pending:
            stop.check()
            try:
                together = [landed.get(timeout=WAIT_NOTE_S)]
            except queue.Empty:
                self._say_why_waiting(progress)
                continue
            with contextlib.suppress(queue.Empty):  # and those that landed meanwhile: saved at once
                while len(together) < LAND_AT_ONCE:
                    together.append(landed.get_nowait())
            open_drives = len(self.jobs)
            touched: dict[str, None] = {}
            for future in together:
                if future not in pending:
                    continue
                pending.discard(future)
                name = futures[future][0]
                if not self._landed(future, *futures[future], futures, progress):
                    pending.add(future)  # its result was lost with a killed worker: computed again
                    future.add_done_callback(landed.put)
                elif name in self.jobs:
                    touched[name] = None
            for name in touched:
                self._listed(name, progress)
            if len(self.jobs) < open_drives:  # a drive ended: a stopped one's units are cancelled
                pending = {f for f in pending if futures[f][0] in self.jobs}  # once a drive, not once a unit

    def _say_why_waiting(self, progress: Progress) -> None:
        """Nothing landed for a while: say so when the cluster has no worker to run the units."""
        with contextlib.suppress(Exception):  # a scheduler busy answering: try again next time
            if not self.cluster.client.nthreads():
                progress.log(
                    f"the Dask scheduler {self.cluster.client.scheduler.address} has no workers; waiting "
                    "for one (start it with `dask worker ADDRESS`)"
                )

    def _landed(
        self, future: Any, name: str, number: int, futures: Mapping[Any, tuple[str, int]], progress: Progress
    ) -> bool:
        """Take one finished unit (False: its result was lost and it is computed again)."""
        if name not in self.jobs:
            return True  # its drive stopped
        try:
            done = future.result()
        except Exception as exc:
            if future.status != "error":
                return False
            if isinstance(exc, IngestError) or is_disk_full(exc):  # an input changed, a full disk: resumable,
                self.fail(name, str(self.jobs[name]._stopped(exc)), STOPPED)  # as a single job
            else:  # a unit that failed on every try stops its drive (one sentence)
                self.fail(name, f"unit {number} failed: {_sentence(exc)}")
            for other, (n, _) in futures.items():
                if n == name:
                    other.cancel()
            return True
        self.jobs[name].land(done, save=False)  # saved with the units that landed with it (``_listed``)
        try:
            self.merges[name].add(done)
        except (*MERGE_ERRORS, OSError) as exc:
            self._failed_writing(name, exc, f"its merge failed: {_sentence(exc)}")
            return True
        progress.update(done.rows)
        return True

    def _listed(self, name: str, progress: Progress) -> None:
        """Save the drive's ``progress.json`` with the units that landed (one write for those that
        landed together), then finish it if that was its last."""
        job = self.jobs[name]
        try:
            job.manifest.save(job.out_dir)
        except OSError as exc:
            self._failed_writing(name, exc, f"its progress could not be saved: {exc.strerror or exc}")
            return
        if len(job.manifest.done) == len(job.units):  # its last unit (a count: constant per unit)
            self.finish(name)
            progress.set_note(f"{len(self.rows)}/{self.total_drives} drives done")

    def finish(self, name: str) -> None:
        """Finish a drive whose units have all landed (its merge's end, run.json and report on a worker);
        whatever fails in it fails that drive alone."""
        job = self.jobs[name]
        try:
            merge = self.merges[name]
            # what a single job warns of too: the demo checkpoints on a real drive, plug-ins not offered
            said = [*job.config.warnings(job.drive.synthetic), *job.drive.warnings]
            job.finish(said, outputs=merge.finish)
            self.rows[name] = self._row(job, merge.frames)
        except JobStopped as exc:
            self.fail(name, str(exc), STOPPED)
            return
        except Exception as exc:
            self._failed_writing(name, exc, f"its finish failed: {_sentence(exc)}")
            return
        job.close()
        del self.jobs[name]
        del self.merges[name]


def run_fleet(config: FleetConfig, *, resume: bool = False, started_at: float | None = None) -> FleetResult:
    """Run (or with ``resume`` continue) a fleet; raises ``FleetError`` (one sentence) when it cannot run.
    A drive that cannot be read or fails has its row with the reason; see ``FleetResult.failed``."""
    started_at = time.time() if started_at is None else started_at
    out_dir = Path(config.out_dir)
    use_system_allocator()
    try:
        drives, skipped = find_drives(config.drives, leave_out=out_dir)
    except FleetDrivesError as exc:
        raise FleetError(str(exc)) from None
    try:
        lock = lock_out_dir(out_dir, "fleet's output directory")  # one fleet per folder, for its life
    except JobError as exc:
        raise FleetError(str(exc)) from None
    try:
        if not resume:
            try:
                check_new_out_dir(out_dir)
            except JobError as exc:
                raise FleetError(str(exc)) from None
        try:
            open_algorithms(config.job)  # a plug-in that does not load: said before the cluster starts
        except JobError as exc:
            raise FleetError(str(exc)) from None
        fingerprint = _fleet_fingerprint(config)
        previous = finished_fleet(out_dir) if resume else None
        if resume:
            _check_resumable(out_dir, fingerprint)
            try:
                remove_temporaries(out_dir)  # the fleet's own files, cut short by a kill
            except OSError as exc:
                raise FleetError(f"cannot clear {out_dir}: {exc.strerror or exc}") from None
        cluster = Cluster(config)
        try:
            fleet = _Fleet(config, cluster, resume, started_at)
            models = fleet.models()
            _write_start(out_dir, config, fingerprint, started_at)
            fleet.total_drives = len(drives)
            for drive in drives:
                fleet.open(drive, models)
            total = sum(job.drive.count(job.units[n]) for job in fleet.jobs.values() for n in job.todo())
            progress = Progress(total, config.job.progress, config.job.log_every_s)
            if cluster.dashboard:
                progress.log(f"Dask dashboard: {cluster.dashboard}")
            for warning in fleet.placement.warnings:
                progress.log(f"warning: {warning}")
            progress.set_note(f"{len(fleet.rows)}/{len(drives)} drives done")
            try:
                fleet.run(progress)
            except KeyboardInterrupt:
                for name in list(fleet.jobs):
                    fleet.fail(name, "interrupted", STOPPED)
                raise
            finally:
                progress.close()
            rows = [fleet.rows[d.name] for d in drives]
            kept = {
                k: out_dir / n
                for k, n in (("drives", DRIVES_PARQUET), ("fleet", FLEET_JSON), ("page", FLEET_HTML))
            }
            done = all(r["outcome"] == COMPLETE for r in rows) and all(p.is_file() for p in kept.values())
            if previous is not None and total == 0 and done:  # nothing was done: the fleet's record stays
                wall = float(previous.get("wall_s") or 0.0)
                return FleetResult(out_dir, rows, kept, wall, cluster.describe(), already_complete=True)
            wall = time.time() - started_at
            try:
                files = _write_fleet(out_dir, rows, cluster.describe(), config, skipped, started_at, wall)
            except OSError as exc:
                raise _unwritten(out_dir, exc) from exc
            return FleetResult(out_dir, rows, files, wall, cluster.describe())
        finally:
            cluster.close()
    finally:
        unlock_out_dir(lock)


def _unwritten(out_dir: Path, exc: OSError) -> JobError:
    """The sentence for the fleet's own files that could not be written: on a full disk, resumable."""
    what = f"the fleet's {DRIVES_PARQUET}, {FLEET_JSON} and {FLEET_HTML} could not be written"
    if is_disk_full(exc):
        return JobStopped(
            f"the disk holding {out_dir} is full ({what}); free some space and rerun with "
            "--resume to continue"
        )
    return FleetError(f"{what} ({exc.strerror or exc}); rerun with --resume once it is fixed")


def finished_fleet(out_dir: Path) -> dict[str, Any] | None:
    """``out_dir``'s fleet.json where it holds a fleet that finished with every drive complete, else None."""
    try:
        record = read_run_json(Path(out_dir) / FLEET_JSON)
    except ReportsError:
        return None
    totals = record.get("totals") or {}
    if record.get("finished") and not record.get("resumable") and totals.get("failed") == 0:
        return record
    return None


def _fleet_fingerprint(config: FleetConfig) -> dict[str, Any]:
    """What every drive's outputs depend on, fleet-wide: the drives' settings (``job.identity``)."""
    return {"settings": output_settings(config.job)}


def _check_resumable(out_dir: Path, fingerprint: dict[str, Any]) -> None:
    """Refuse to resume a fleet whose settings changed (as a single job is refused), before any drive
    is touched: its finished drives stay as they are."""
    try:
        before = read_run_json(out_dir / FLEET_JSON)
    except ReportsError:
        return  # none yet (killed before it was written), or not ours: each drive checks its own
    changed = difference(before.get("fingerprint") or {}, fingerprint) if before.get("fingerprint") else None
    if changed:
        raise named(
            FleetError(
                f"cannot resume the fleet in {out_dir}: {changed}; rerun with the settings it was started "
                "with, or choose a new --out"
            ),
            *changed.settings,
        )


def _write_start(out_dir: Path, config: FleetConfig, fingerprint: dict[str, Any], started_at: float) -> None:
    """``fleet.json`` as the fleet starts (``finished`` null): what a resume checks its settings against."""
    try:
        if (out_dir / FLEET_JSON).is_file() and read_run_json(out_dir / FLEET_JSON).get("fingerprint"):
            return  # a resumed fleet keeps its record until it finishes again
    except ReportsError:
        pass
    record = {
        "schema_version": "1",
        "drives_source": str(config.drives),
        "fingerprint": fingerprint,
        "settings": json_safe(config.job.settings()),
        "started": datetime.fromtimestamp(started_at, UTC).isoformat(),
        "finished": None,
    }
    try:
        write_run_json(out_dir / FLEET_JSON, record)
    except (OSError, ReportsError) as exc:
        raise FleetError(f"cannot write to the fleet's output directory {out_dir}: {exc}") from None


def _write_fleet(
    out_dir: Path,
    rows: list[dict[str, Any]],
    cluster: dict[str, Any],
    config: FleetConfig,
    skipped: list[str],
    started_at: float,
    wall: float,
) -> dict[str, Path]:
    frames = sum(r["frames_total"] or 0 for r in rows)
    fleet = {
        "schema_version": "1",
        "drives_source": str(config.drives),
        "fingerprint": _fleet_fingerprint(config),
        "cluster": cluster,
        "settings": json_safe(config.job.settings()),
        "started": datetime.fromtimestamp(started_at, UTC).isoformat(),
        "finished": datetime.now(UTC).isoformat(),
        "wall_s": round(wall, 3),
        "totals": {
            "drives": len(rows),
            "complete": sum(r["outcome"] == COMPLETE for r in rows),
            "failed": sum(r["outcome"] != COMPLETE for r in rows),  # stopped ones too: see "resumable"
            "frames_total": frames,
            "frames_ok": sum(r["frames_ok"] or 0 for r in rows),
            "frames_per_s": round(frames / wall, 3) if wall > 0 else None,
        },
        "drives": [{k: r[k] for k in ("drive", "outcome", "error", "frames_total", "report")} for r in rows],
        "resumable": [r["drive"] for r in rows if r["outcome"] == STOPPED],  # what --resume continues
        "skipped": skipped,
    }
    return {
        "drives": write_drives(rows, out_dir / DRIVES_PARQUET),
        "fleet": write_run_json(out_dir / FLEET_JSON, fleet),
        "page": write_fleet_page(rows, fleet, out_dir),
    }


__all__ = ["FleetConfig", "FleetError", "FleetResult", "finished_fleet", "run_fleet"]
