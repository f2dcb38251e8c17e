"""A fleet of drives on a Dask cluster: every drive's units of work spread over the workers, each drive
merged as soon as its last unit lands.

Built on Dask's own futures (``distributed.Client.submit`` / ``as_completed``), not joblib: a drive
is merged the moment its last unit lands, which needs each result as it completes rather than all of
them in order, and a unit that fails must stop only its drive. The client (this process) holds every
drive's ``DriveJob``: it opens the drives, lists their units, keeps their ``progress.json`` and
merges them; the workers (``job.fleet_worker``) run units into the drives' part files, so the workers
and the client must see the inputs and the fleet's folder at the same paths (a shared file system).
A worker killed mid-unit costs only that unit: Dask runs it again elsewhere. The whole fleet killed
and rerun with ``resume`` redoes only the units that had not landed. A drive that cannot be read gets
its row in ``drives.parquet`` with the one sentence why; the others complete.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from inference.errors import InferenceError
from inference.hardware import Placement, available_cores
from inference.meta import ModelInfo
from inference.network import describe_network
from ingest import IngestError, open_drive
from job import stop
from job.config import JobConfig
from job.drive_job import DriveJob, prepare_drive_job
from job.fleet_drives import FleetDrive, FleetDrivesError, find_drives
from job.fleet_worker import run_unit_task
from job.memory import use_system_allocator
from job.progress import Progress
from job.result import JobError
from job.workdir import check_new_out_dir, starts_fresh
from reports.errors import ReportsError
from reports.fleet_outputs import COMPLETE, drive_row, failed_row, write_drives, write_fleet_page
from reports.layout import DRIVES_PARQUET, FLEET_JSON, RUN_JSON
from reports.run_json import json_safe, read_run_json, write_run_json

EXIT_SOME_DRIVES_FAILED = 5


class FleetError(JobError):
    """The fleet could not run (no drives, a cluster that does not answer): one sentence."""


@dataclass(frozen=True, slots=True)
class FleetConfig:
    """A fleet job: where its drives are, where its outputs go, the settings of every drive's job, and
    where it runs.

    - ``drives``: a folder of drives or a manifest file (``job.fleet_drives``).
    - ``job``: every drive's ``JobConfig`` (its inputs, output folder and name are each drive's own).
    - ``workers`` / ``threads_per_worker``: a local cluster of that many worker processes, each running
      the networks with that many threads; ``None`` = two threads per worker, as many workers as fill
      the cores (on 2 cores: one worker of two threads, OpenVINO's two streams).
    - ``scheduler``: ``tcp://HOST:8786`` or a scheduler file: join that cluster instead (its workers
      run the networks with ``threads_per_worker`` threads, 2 when not given).
    """

    drives: Path
    out_dir: Path
    job: JobConfig
    workers: int | None = None
    threads_per_worker: int | None = None
    scheduler: str | None = None
    connect_timeout_s: float = 10.0


@dataclass
class FleetResult:
    """How a fleet ended: a row per drive (``drives.parquet``'s), its files and time."""

    out_dir: Path
    rows: list[dict[str, Any]]
    files: dict[str, Path]
    wall_s: float
    cluster: dict[str, Any] = field(default_factory=dict)

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["outcome"] != COMPLETE]


class _Cluster:
    """A Dask client on a local cluster of our own, or on an existing one (``FleetConfig.scheduler``)."""

    def __init__(self, config: FleetConfig) -> None:
        from distributed import Client, LocalCluster

        self.cluster = None
        if config.scheduler:
            target = {"scheduler_file": config.scheduler} if Path(config.scheduler).is_file() else {
                "address": config.scheduler
            }
            try:
                self.client = Client(**target, timeout=config.connect_timeout_s)
            except (OSError, TimeoutError, ValueError) as exc:
                raise FleetError(
                    f"the Dask scheduler {config.scheduler} does not answer ({type(exc).__name__}); start "
                    "it, or leave --scheduler out to run on a local cluster"
                ) from None
            self.workers = len(self.client.scheduler_info().get("workers", {}))
            self.threads = config.threads_per_worker or 2
        else:
            cores = available_cores()
            self.threads = config.threads_per_worker or min(2, cores)
            self.workers = config.workers or max(1, cores // self.threads)
            self.cluster = LocalCluster(
                n_workers=self.workers,
                threads_per_worker=1,  # a task at a time per worker: its networks use ``threads``
                processes=True,
                dashboard_address=":0" if _has_dashboard() else None,
                silence_logs=logging.ERROR,
            )
            self.client = Client(self.cluster)
        self.dashboard = self.client.dashboard_link if _has_dashboard() else None

    def describe(self) -> dict[str, Any]:
        return {
            "scheduler": self.client.scheduler.address,
            "local": self.cluster is not None,
            "workers": self.workers,
            "threads_per_worker": self.threads,
            "dashboard": self.dashboard,
        }

    def close(self) -> None:
        with contextlib.suppress(Exception):  # closing a cluster that is going away anyway
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()


def _has_dashboard() -> bool:
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return False
    return True


def _check_out_dir(out_dir: Path, resume: bool) -> None:
    if not resume:
        check_new_out_dir(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)


class _Fleet:
    """The client's side of a fleet run (see the module docstring)."""

    def __init__(self, config: FleetConfig, cluster: _Cluster, resume: bool, started_at: float) -> None:
        self.config, self.cluster, self.resume, self.started_at = config, cluster, resume, started_at
        self.base = replace(
            config.job,
            inference=replace(config.job.inference, threads=cluster.threads),
            progress="quiet",
        )
        self.placement = Placement.resolve(self.base.inference)
        self.rows: dict[str, dict[str, Any]] = {}
        self.jobs: dict[str, DriveJob] = {}
        self.total_drives = 0

    def models(self) -> dict[str, ModelInfo]:
        inference = self.base.inference
        try:
            return {
                "enet": describe_network(inference.enet_weights, "enet", self.placement),
                "lanenet": describe_network(inference.lanenet_weights, "lanenet", self.placement),
            }
        except InferenceError as exc:
            raise FleetError(str(exc)) from exc

    def open(self, drive: FleetDrive, models: Mapping[str, ModelInfo]) -> None:
        """Open a drive's job, or give it its row: failed (unreadable), or complete already."""
        out = self.config.out_dir / drive.name
        config = replace(self.base, inputs=drive.inputs, out_dir=out, drive=drive.name)
        inputs = [str(p) for p in drive.inputs]
        try:
            opened = open_drive(list(drive.inputs), config.ingest)
        except IngestError as exc:
            self.rows[drive.name] = failed_row(drive.name, inputs, str(exc))
            return
        try:
            if self.resume:
                starts_fresh(Path(config.out_dir))
            else:
                check_new_out_dir(Path(config.out_dir))
            job, _ = prepare_drive_job(
                config, opened, models, self.placement, resume=self.resume, started_at=self.started_at
            )
        except JobError as exc:
            opened.close()
            self.rows[drive.name] = failed_row(drive.name, inputs, str(exc))
            return
        if job.manifest.complete:
            opened.close()
            self.rows[drive.name] = self._row(job)
            return
        job.manifest.begin_session(self.started_at)
        job.manifest.save(job.out_dir)
        self.jobs[drive.name] = job

    def _row(self, job: DriveJob) -> dict[str, Any]:
        name = job.config.drive_name
        run = read_run_json(job.out_dir / RUN_JSON)  # its whole time: from the fleet's start
        wall = float(run.get("timing", {}).get("whole_s") or run.get("wall_s") or 0.0)
        return drive_row(
            name, [str(p) for p in job.config.inputs], job.out_dir,
            units=len(job.units), wall_s=wall, fleet_dir=self.config.out_dir,
        )  # fmt: skip

    def fail(self, name: str, why: str) -> None:
        job = self.jobs.pop(name)
        job.manifest.end_session(f"stopped: {why}")
        with contextlib.suppress(OSError):
            job.manifest.save(job.out_dir)
        job.drive.close()
        self.rows[name] = failed_row(name, [str(p) for p in job.config.inputs], why, units=len(job.units))

    def run(self, progress: Progress) -> None:
        from distributed import as_completed

        futures = {}
        for priority, (name, job) in enumerate(self.jobs.items()):
            for number in job.todo():
                future = self.cluster.client.submit(
                    run_unit_task, job.config, number, job.units[number],
                    key=f"roadconf-{name}-unit{number:05d}-{int(self.started_at * 1000)}",
                    retries=2, priority=-priority, pure=False,
                )  # fmt: skip
                futures[future] = (name, number)
        for name, job in list(self.jobs.items()):
            if not job.todo():  # every unit landed before a kill: merge now
                self.finish(name)
        landing = as_completed(list(futures))
        for future in landing:
            stop.check()
            name, number = futures[future]
            if name not in self.jobs:
                continue  # its drive stopped
            try:
                done = future.result()
            except Exception as exc:
                if future.status != "error":  # its result was lost with a killed worker: computed again
                    landing.add(future)
                    continue
                # a unit that failed on every try stops its drive (one sentence)
                why = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                self.fail(name, f"unit {number} failed: {why}")
                for other, (n, _) in futures.items():
                    if n == name:
                        other.cancel()
                continue
            job = self.jobs[name]
            job.land(done)
            if not job.todo():
                self.finish(name)
                progress.set_note(f"{len(self.rows)}/{self.total_drives} drives done")
            progress.update(done.rows)

    def finish(self, name: str) -> None:
        job = self.jobs[name]
        try:
            job.finish(list(job.drive.warnings))
        except (JobError, ReportsError, OSError) as exc:
            self.fail(name, f"its merge failed: {exc}")
            return
        self.rows[name] = self._row(job)
        job.drive.close()
        del self.jobs[name]


def run_fleet(config: FleetConfig, *, resume: bool = False, started_at: float | None = None) -> FleetResult:
    """Run (or with ``resume`` continue) a fleet; raises ``FleetError`` (one sentence) when it cannot run.
    A drive that cannot be read or fails has its row with the reason; see ``FleetResult.failed``."""
    started_at = time.time() if started_at is None else started_at
    out_dir = Path(config.out_dir)
    use_system_allocator()  # the client merges every drive
    try:
        drives, skipped = find_drives(config.drives, leave_out=out_dir)
    except FleetDrivesError as exc:
        raise FleetError(str(exc)) from None
    if resume:
        out_dir.mkdir(parents=True, exist_ok=True)
    else:
        check_new_out_dir(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
    cluster = _Cluster(config)
    try:
        fleet = _Fleet(config, cluster, resume, started_at)
        models = fleet.models()
        fleet.total_drives = len(drives)
        for drive in drives:
            fleet.open(drive, models)
        total = sum(job.drive.count(job.units[n]) for job in fleet.jobs.values() for n in job.todo())
        progress = Progress(total, config.job.progress, config.job.log_every_s)
        if cluster.dashboard:
            progress.log(f"Dask dashboard: {cluster.dashboard}")
        progress.set_note(f"{len(fleet.rows)}/{len(drives)} drives done")
        try:
            fleet.run(progress)
        except KeyboardInterrupt:
            for name in list(fleet.jobs):
                fleet.fail(name, "interrupted")
            raise
        finally:
            progress.close()
        rows = [fleet.rows[d.name] for d in drives]
        wall = time.time() - started_at
        files = _write_fleet(out_dir, rows, cluster.describe(), config, skipped, started_at, wall)
        return FleetResult(out_dir, rows, files, wall, cluster.describe())
    finally:
        cluster.close()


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
        "cluster": cluster,
        "settings": json_safe(config.job.settings()),
        "started": datetime.fromtimestamp(started_at, UTC).isoformat(),
        "finished": datetime.now(UTC).isoformat(),
        "wall_s": round(wall, 3),
        "totals": {
            "drives": len(rows),
            "complete": sum(r["outcome"] == COMPLETE for r in rows),
            "failed": sum(r["outcome"] != COMPLETE for r in rows),
            "frames_total": frames,
            "frames_ok": sum(r["frames_ok"] or 0 for r in rows),
            "frames_per_s": round(frames / wall, 3) if wall > 0 else None,
        },
        "drives": [{k: r[k] for k in ("drive", "outcome", "error", "frames_total", "report")} for r in rows],
        "skipped": skipped,
    }
    return {
        "drives": write_drives(rows, out_dir / DRIVES_PARQUET),
        "fleet": write_run_json(out_dir / FLEET_JSON, fleet),
        "page": write_fleet_page(rows, fleet, out_dir),
    }


__all__ = ["EXIT_SOME_DRIVES_FAILED", "FleetConfig", "FleetError", "FleetResult", "run_fleet"]
