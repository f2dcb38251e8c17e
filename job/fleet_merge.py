"""A fleet's drive merged on the workers: a Dask actor per drive takes its units in as they land and, after
the last, writes run.json and the report, so the client keeps only the bookkeeping.

``DriveMerge`` is the actor (it lives in a worker process: the drive's side topics are read there, its
parts and outputs are on the shared file system). ``RemoteMerge`` is the client's handle: ``add`` sends a
landed unit's record without waiting, ``finish`` waits for the drive's outputs. An actor lost with its
worker is made again on another and given every landed unit again (the merge starts over from the parts,
which stay until the drive is complete), up to ``REMAKES`` times. Dask may make an actor lost with its
worker again by itself: such an actor has none of the units, says so (``MergeLost``) and is replayed
too. An error of the merge itself (a full disk, a damaged part) fails the drive, as it would a single
job.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ingest import IngestError, open_drive
from job.config import JobConfig
from job.finish import OutputsMerge, finish_outputs
from job.manifest import UnitDone
from job.memory import give_back
from job.merge import Part, Slot
from job.result import JobError
from job.side_messages import SideMessages
from job.workdir import part_paths
from reports.errors import ReportsError
from reports.fleet_outputs import frames_fields

#: Times a drive's merge is made again after losing its worker, before the drive fails.
REMAKES = 3
#: Seconds between checks that a merge's worker is still there, while waiting for it.
POLL_S = 1.0
#: What an error of the merge itself is (the drive fails); anything else means the actor was lost.
MERGE_ERRORS = (JobError, ReportsError, IngestError)


class MergeLost(Exception):
    """The actor is not the one the units were sent to: Dask made it again after its worker died."""


class DriveMerge:
    """One drive's merge in a worker process (see the module docstring)."""

    def __init__(self, config: JobConfig, slots: Sequence[Slot], topics: Sequence[str]) -> None:
        self.config, self.out_dir = config, Path(config.out_dir)
        self.slots, self.topics = list(slots), list(topics)
        self._merge: OutputsMerge | None = None
        self.count = 0  # units taken in

    @property
    def merge(self) -> OutputsMerge:
        """The merge, opened by the first unit only: an actor Dask made again after its worker died is
        never sent unit 0, so it never opens (or truncates) the files the actor made in its place
        writes."""
        if self._merge is None:
            drive = open_drive(list(self.config.inputs), self.config.ingest)
            try:
                side = SideMessages.from_drive(drive)
            finally:
                drive.close()
            self._merge = OutputsMerge(self.out_dir, self.slots, self.config, self.topics, side)
        return self._merge

    def add(self, done: UnitDone, position: int) -> int:
        """Take in the ``position``-th unit sent (from 0); the rows written so far."""
        if position != self.count:
            raise MergeLost(f"unit {position} sent to a merge that took in {self.count}")
        try:
            self.merge.add(Part(done, *part_paths(self.out_dir, done.number)))
        except OSError as exc:  # said as the merge's own error, never as a lost worker
            self.merge.abort()
            raise ReportsError(f"merging {self.out_dir} failed: {exc.strerror or exc}") from None
        except BaseException:
            self.merge.abort()
            raise
        self.count += 1
        give_back()  # what the merge freed, back before the next unit (as a single job's merge does)
        return self.merge.merge.rows_written

    def finish(
        self, info: dict[str, Any], units: int
    ) -> tuple[dict[str, Path], dict[str, Any], dict[str, Any]]:
        """All ``units`` are in: the outputs, run.json and the report (``job.finish.finish_outputs``);
        their files, the side topics' counts and the drive row's figures (``frames_fields``)."""
        if units != self.count:
            raise MergeLost(f"the merge took in {self.count} of {units} units")
        try:
            files = finish_outputs(self.merge, info, self.config.reports)
            return files, self.merge.side.counts, frames_fields(self.out_dir)
        except OSError as exc:
            raise ReportsError(f"finishing {self.out_dir} failed: {exc.strerror or exc}") from None

    def abort(self) -> None:
        if self._merge is not None:
            self._merge.abort()


class RemoteMerge:
    """The client's handle on a drive's ``DriveMerge`` (see the module docstring). Nothing here waits for
    a worker until ``finish``: the actor is asked for when the drive opens and used once it is there."""

    def __init__(self, client: Any, config: JobConfig, slots: Sequence[Slot], topics: Sequence[str]) -> None:
        self.client, self.args = client, (config, list(slots), list(topics))
        self.added: list[UnitDone] = []
        self.remakes = 0
        #: The drive row's figures of its frames, once finished (``reports.fleet_outputs.frames_fields``).
        self.frames: dict[str, Any] | None = None
        self.future: Any = None
        self._make()

    def _make(self) -> None:
        if self.future is not None:  # never made again by Dask behind our back
            with contextlib.suppress(Exception):
                self.future.release()
        self.future = self.client.submit(DriveMerge, *self.args, actor=True, pure=False)
        self.actor: Any = None
        self.calls: list[Any] = []  # the adds sent to this actor and not yet seen through
        self.sent = 0

    def add(self, done: UnitDone) -> None:
        """Take a landed unit: sent to the merge without waiting for it (an add that failed before is
        dealt with first)."""
        self.added.append(done)
        self._through(wait=False)

    def finish(self, info: dict[str, Any]) -> tuple[dict[str, Path], dict[str, Any]]:
        """Wait for every add, then the drive's outputs (``DriveJob.finish``'s ``outputs``)."""
        while True:
            self._through(wait=True)
            try:
                files, counts, self.frames = self._wait(self.actor.finish(info, len(self.added)))
                return files, counts
            except MERGE_ERRORS:
                raise
            except Exception as exc:  # the actor's worker died (or its connection did)
                self._lost(exc)

    def _through(self, wait: bool) -> None:
        """Send what the actor has not been sent, and see the adds through (all of them, with ``wait``):
        a merge error is raised, a lost actor made again (and every add sent to it again)."""
        while True:
            try:
                if self.actor is None:
                    if not (wait or self.future.done()):
                        return  # no worker has it yet
                    self.actor = self._bound(self.future.result())
                while self.sent < len(self.added):
                    self.calls.append(self.actor.add(self.added[self.sent], self.sent))
                    self.sent += 1
                while self.calls and (wait or self.calls[0].done()):
                    self._wait(self.calls[0])
                    self.calls.pop(0)
                return
            except MERGE_ERRORS:
                raise
            except Exception as exc:
                self._lost(exc)

    def _bound(self, actor: Any) -> Any:
        """The actor's handle bound to our client: a handle binds to the default client, and a fleet
        on ``--scheduler`` does not make its client the process's default."""
        if getattr(actor, "_client", True) is None:
            with self.client.as_current():
                actor._try_bind_worker_client()  # Dask's own binding, with our client current
        return actor

    def _lost(self, why: BaseException) -> None:
        self.remakes += 1
        if self.remakes > REMAKES:
            lost = f"{self.remakes} times ({type(why).__name__})"
            raise JobError(f"its merge was lost with its worker {lost}")
        self._make()

    def _wait(self, call: Any) -> Any:
        """The result of an actor call; ``MergeLost`` as soon as the actor's worker is gone (a call to a
        dead worker's actor may otherwise wait for ever)."""
        while True:
            try:
                return call.result(timeout=POLL_S)
            except TimeoutError:
                if not self._alive():
                    raise MergeLost("its worker is gone") from None

    def _alive(self) -> bool:
        try:
            workers = self.client.scheduler_info().get("workers", {})  # asked of the scheduler now
        except Exception:
            return True  # the scheduler busy: ask again on the next poll
        return self.future.status == "finished" and getattr(self.actor, "_address", None) in workers

    def abort(self) -> None:
        """A drive that stopped: its merge's unfinished files deleted, if its actor is still there."""
        with contextlib.suppress(Exception):  # a lost actor left only files that a resume deletes
            if self.actor is not None:
                self.actor.abort().result(timeout=30)
            self.future.release()
