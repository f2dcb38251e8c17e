"""One unit of work of an open drive through the networks and the CPU stages into its two part files.

A ``UnitProcessor`` holds what turning units into parts needs, whatever process it runs in (the job's
own, or a fleet's worker): the drive, the networks, the algorithms taking part, the batch pipeline
(the networks a batch ahead) and the CPU stages (``job.cpu_stages``). ``run_unit`` writes the unit's
parts under their ``.partial`` names, renames them into place when complete, and writes its record
(``UnitDone``) beside them; on any failure its unfinished files are deleted and the error raised.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from fusion import RoadAlgorithm
from fusion.errors import FusionConfigError
from fusion.learned_rule import read_rule
from fusion.registry import get_algorithms
from fusion.rules import get_rule
from inference.hardware import available_cores
from inference.runner import NetworkRunner
from ingest import Drive, Frame, WorkUnit
from ingest.prefetch import Prefetched
from job import stop
from job.config import JobConfig
from job.cpu_stages import CpuStages, check_picklable
from job.frames import BatchPipeline
from job.manifest import UnitDone
from job.result import JobError
from job.workdir import part_names, part_paths, parts_dir, unit_record_path
from reports.outputs import DriveOutputs
from reports.records import FrameRecord


def _timed_batches(batches: Iterator[list[Frame]]) -> Iterator[tuple[list[Frame], float]]:
    """Batches with the milliseconds per frame the consumer waited for each (decode not overlapped)."""
    while True:
        start = time.perf_counter()
        try:
            batch = next(batches)
        except StopIteration:
            return
        yield batch, (time.perf_counter() - start) * 1000.0 / max(len(batch), 1)


@dataclass(frozen=True, slots=True, eq=False)
class BegunUnit:
    """A unit begun: its batches (decoding ahead; the first one in the networks when begun while the
    unit before it runs) and the drive's warnings from before it."""

    unit: WorkUnit
    batches: Prefetched[Frame]
    timed: Iterator[tuple[list[Frame], float]]
    warnings_before: list[str]

    def close(self) -> None:
        """Stop its decode thread."""
        self.batches.close()


def decode_ahead(drive: Drive, unit: WorkUnit, batch_size: int) -> BegunUnit:
    """``unit``'s frames decoding from now on, none in the networks yet: the next unit, or a job's first,
    begun while its networks compile so that its first batch is ready when they are
    (``UnitProcessor(ahead=)``)."""
    warnings_before = list(drive.warnings)  # before its decode thread can add any
    batches = drive.batches(unit, batch_size)
    return BegunUnit(unit, batches, _timed_batches(batches), warnings_before)


def open_algorithms(config: JobConfig) -> list[RoadAlgorithm]:
    """The job's algorithms, in its order (``fusion.registry``), with its fusion rule loaded (and the
    learned rule's file read); a plug-in of either that does not load, or a rule file that is not one,
    is one sentence (``JobError``)."""
    try:
        get_rule(config.fusion.rule)
        if config.fusion.model is not None:
            read_rule(config.fusion.model)
        algorithms = get_algorithms(config.fusion.algorithms, config.postproc)
    except FusionConfigError as exc:
        raise JobError(str(exc)) from None
    if config.cpu_workers:
        check_picklable(algorithms)
    return algorithms


class UnitProcessor:
    """Units of one drive into part files (see the module docstring); ``close`` when done."""

    def __init__(
        self,
        config: JobConfig,
        drive: Drive,
        runner: NetworkRunner,
        algorithms: Sequence[RoadAlgorithm] | None = None,
        on_frames: Callable[[int], None] | None = None,
        on_warmed_up: Callable[[int], None] | None = None,
        ahead: BegunUnit | None = None,
    ) -> None:
        """``ahead``: the first unit to run, decoding already (``decode_ahead``)."""
        self.config, self.drive, self.runner = config, drive, runner
        if algorithms is None:
            algorithms = open_algorithms(config)
        self.algorithms = list(algorithms)
        self.pipeline = BatchPipeline(runner)
        workers = config.cpu_workers
        if workers is None:  # on the CPU the networks keep every core busy: finish frames in process
            workers = 0 if runner.device == "cpu" else min(max(available_cores() - 1, 0), 8)
        self.cpu_stages = CpuStages(self.algorithms, config.fusion, config.reports, workers)
        self._on_frames, self._on_warmed_up = on_frames, on_warmed_up
        self._warmed_up = False
        self._networks_closed = False
        #: The next unit, begun by ``run_unit(then=...)`` (its first batch is in the networks) or decoding
        #: ahead of the networks (``ahead``).
        self._started: BegunUnit | None = ahead

    def run_unit(
        self,
        number: int,
        unit: WorkUnit,
        out_dir: Path,
        then: WorkUnit | None = None,
    ) -> UnitDone:
        """Process ``unit`` (number ``number`` of its drive) into its part files in ``out_dir``;
        ``then``: the unit to run next, whose first batch goes into the networks before this unit's last
        is collected, so that they do not wait while this one is closed and lands (a measured share of
        every unit: benchmarks/RESULTS.md)."""
        t0 = time.perf_counter()
        frames_name, mcap_name = part_names(number)
        started, self._started = self._started, None
        if started is not None and started.unit != unit:  # not the unit begun: its batch is let go
            self._discard(started)
            started = None
        warnings_before = started.warnings_before if started is not None else list(self.drive.warnings)
        names = {"frames_name": frames_name, "mcap_name": mcap_name, "drive": self.config.drive_name}
        try:
            outputs = DriveOutputs(parts_dir(out_dir), self.config.reports, **names)
        except BaseException:
            if started is not None:
                self._discard(started)
            raise
        batches = started.batches if started is not None else self.drive.batches(unit, self.runner.batch_size)
        timed = started.timed if started is not None else _timed_batches(batches)
        try:
            with contextlib.closing(batches):  # stops the decode thread on any way out
                for batch, wait_ms in timed:
                    self._write(outputs, self.pipeline.push(batch, wait_ms))
            warnings = tuple(w for w in self.drive.warnings if w not in warnings_before)  # all decoded
            last = self._begin(then) if then is not None else self.pipeline.drain()
            self._write(outputs, last, wait=True)
            outputs.close()
        except BaseException:
            outputs.discard()
            if self._started is not None:  # the next unit begun: let go of it too
                self._discard(self._started)
                self._started = None
            self.pipeline.discard()  # a batch of this unit in flight is not the next unit's first
            raise
        frames_path, mcap_path = part_paths(out_dir, number)
        done = UnitDone(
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
            warnings=warnings,
            seconds=round(time.perf_counter() - t0, 3),
        )
        done.save(unit_record_path(out_dir, number))  # here, where it ran: a fleet's client only lists it
        return done

    def _begin(self, unit: WorkUnit) -> list[FrameRecord]:
        """Start ``unit``'s batches and put its first into the networks; the records of the batch that
        was in flight before it (the running unit's last)."""
        started = decode_ahead(self.drive, unit, self.runner.batch_size)
        try:
            first = next(started.timed, None)
        except BaseException:
            started.close()
            raise
        if first is None:  # no frame: nothing to begin
            started.close()
            return self.pipeline.drain()
        self._started = started
        return self.pipeline.push(*first)

    def _discard(self, started: BegunUnit) -> None:
        """Let go of a unit begun and not run (its decode thread stopped, its first batch collected)."""
        started.close()
        self.pipeline.discard()

    def _write(self, outputs: DriveOutputs, records: Sequence[FrameRecord], wait: bool = False) -> None:
        """Hand the records to the CPU stages and write what they finished (a batch at a time: where a
        stop request that a signal could not deliver is honoured, ``job.stop``)."""
        stop.check()
        if records and not self._warmed_up:  # the first batch is through the networks: start-up ends
            self._warmed_up = True
            if self._on_warmed_up is not None:
                self._on_warmed_up(len(records))
        for record in records:
            self.cpu_stages.submit(record)
        written = 0
        for item in self.cpu_stages.ready(wait):
            outputs.write(item)
            written += 1
        if self._on_frames is not None:
            self._on_frames(written)

    def close(self, networks: bool = True) -> None:
        """Stop the CPU stages' workers and, with ``networks``, release the networks (waiting for any
        batch a failure left in flight)."""
        if self._started is not None:  # a unit begun that did not run (the job stopped before it)
            self._discard(self._started)
            self._started = None
        self.cpu_stages.close()
        if networks and not self._networks_closed:
            self._networks_closed = True
            self.runner.close()
