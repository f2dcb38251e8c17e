"""Merging a job's part files into ``frames.parquet`` and ``annotated.mcap``, as the units land.

Every job, resumed or not, single or in a fleet, and every fusion re-run, ends here, so the outputs
depend only on the parts' content and the drive's units: never on how the drive was cut into units, on
a kill and ``--resume``, on the order the units landed in, or on where they ran.

- Rows: inputs in the drive's order; within an input, its topics' rows merged by record time (ties by
  topic name, then frame index): the record order of the bag. A row goes out as soon as no unit that
  has not landed can come before it, so the merge keeps up with the units and, after the last one, only
  its own rows are left (``add`` takes a unit as it lands; ``close`` ends the merge). At most one part
  per topic is read at a time; rows go out in row groups of ``table_row_group_rows``.
- Rows pass through the temporal pass (``job.temporal_pass``: lane tracks and the temporal map) on
  their way out, in small batches, so it keeps up too.
- Messages, in the rows' order: each row's own messages (as its unit stored them), then its temporal
  messages, then its camera calibration (``job.side_messages``); each GPS fix goes before the first
  row recorded after it. The file is therefore in record order, which is log-time order whenever the
  header stamps follow the recording, as a camera's do; readers and Foxglove find messages by the
  file's chunk indexes either way.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from itertools import groupby
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
from mcap.reader import make_reader

from fusion.config import FusionConfig
from job.manifest import UnitDone
from job.side_messages import SideMessages
from job.temporal_pass import TemporalPass
from postproc.config import PostprocConfig
from reports.config import ReportsConfig
from reports.encoding import Message
from reports.errors import ReportsError
from reports.mcap_messages import message_sequence
from reports.mcap_writer import SCHEMA_KINDS, McapAnnotatedWriter
from reports.parquet_writer import ParquetFramesWriter


@dataclass(frozen=True, slots=True)
class Part:
    """A landed unit and its two files."""

    unit: UnitDone
    frames: Path
    mcap: Path


@dataclass(frozen=True, slots=True)
class Slot:
    """Where a unit's rows go: its number, input, topic and first frame index (``WorkUnit``'s)."""

    number: int
    source: str
    topic: str
    start: int


# -- rows -----------------------------------------------------------------------------------------------


class _TopicStream:
    """One topic's rows of one input, part after part in frame order, as far as its parts have landed."""

    def __init__(self, topic: str, numbers: list[int]) -> None:
        self.topic, self.numbers = topic, numbers
        self.next_part = 0
        self.part: Part | None = None
        self.table: pa.Table | None = None
        self.row = 0
        self.keys: list[tuple[int, str, int]] = []

    def head(self, landed: dict[int, Part]) -> tuple[int, str, int] | bool | None:
        """The key of the next row; None when the topic is done; False when its next part has not landed."""
        while self.table is None or self.row >= self.table.num_rows:
            self.table, self.part = None, None
            if self.next_part == len(self.numbers):
                return None
            part = landed.get(self.numbers[self.next_part])
            if part is None:
                return False
            self.next_part += 1
            try:
                table = pq.ParquetFile(part.frames).read(
                    use_threads=False
                )  # not the dataset API: a flat peak
            except (OSError, pa.ArrowException) as exc:
                raise ReportsError(f"cannot read the part {part.frames}: {exc}") from exc
            times, indices = table.column("log_time_ns").to_pylist(), table.column("frame_index").to_pylist()
            self.keys = [(t, self.topic, i) for t, i in zip(times, indices, strict=True)]
            self.table, self.part, self.row = table, part, 0
        return self.keys[self.row]


class RowMerge:
    """The rows of the parts landed so far, in the output order (see the module docstring): ``add`` a
    landed part, then take ``ready()``: every row that no part still to land can come before."""

    def __init__(self, slots: Sequence[Slot]) -> None:
        by_number = sorted(slots, key=lambda s: s.number)
        sources = list(dict.fromkeys(s.source for s in by_number))
        self._sources: list[list[_TopicStream]] = []
        for source in sources:
            mine = [s for s in by_number if s.source == source]
            topics = sorted({s.topic for s in mine})
            self._sources.append(
                [
                    _TopicStream(t, [s.number for s in sorted(mine, key=lambda s: s.start) if s.topic == t])
                    for t in topics
                ]
            )
        self._landed: dict[int, Part] = {}
        self.total = len(by_number)

    def add(self, part: Part) -> None:
        self._landed[part.unit.number] = part

    def ready(self) -> Iterator[tuple[Part, pa.Table, int]]:
        """(part, table, row) of every row that can go out now, in order."""
        while self._sources:
            streams = self._sources[0]
            best: tuple[tuple[int, str, int], int] | None = None
            for order, stream in enumerate(streams):
                key = stream.head(self._landed)
                if key is False:
                    return
                if key is not None and (best is None or (key, order) < best):
                    best = (key, order)  # type: ignore[assignment]
            if best is None:
                self._sources.pop(0)
                continue
            stream = streams[best[1]]
            assert stream.part is not None and stream.table is not None
            yield stream.part, stream.table, stream.row
            stream.row += 1
            if stream.row >= stream.table.num_rows:  # done with the part: let it go
                self._landed.pop(stream.part.unit.number, None)

    @property
    def done(self) -> bool:
        return not self._sources


def _gather(rows: Sequence[tuple[Part, pa.Table, int]]) -> pa.Table:
    """One table of the given rows, taken as runs of consecutive rows of the same part."""
    pieces = []
    for _, run in groupby(enumerate(rows), key=lambda item: (id(item[1][1]), item[1][2] - item[0])):
        run = list(run)
        _, table, first = run[0][1]
        pieces.append(table.slice(first, len(run)))
    return pa.concat_tables(pieces)


# -- messages -------------------------------------------------------------------------------------------


class _PartMessages:
    """One part's messages as it stored them (a frame's together, frames in order), read lazily; its
    file is closed once they are all read (a long drive has more parts than a process may hold open)."""

    def __init__(self, part: Part) -> None:
        self.part = part
        self._file = open(part.mcap, "rb")  # noqa: SIM115 (closed when read, or by the merge on failure)
        self._messages = make_reader(self._file, validate_crcs=True).iter_messages(log_time_order=False)
        self._next: tuple[Any, Any, Any] | None = None
        self.done = False
        self._advance()

    def _advance(self) -> None:
        try:
            self._next = next(self._messages, None)
        except Exception as exc:  # the mcap reader reports damage as several exception types
            self.close()
            raise ReportsError(f"cannot read the part {self.part.mcap}: {exc}") from exc
        if self._next is None:
            self.close()

    def of_frame(self, index: int) -> Iterator[Message]:
        """The messages of frame ``index`` (those next in the file with its sequence)."""
        sequence = message_sequence(index)
        while self._next is not None and self._next[2].sequence == sequence:
            schema, channel, m = self._next
            kind = SCHEMA_KINDS.get(schema.name if schema is not None else "")
            if kind is None:
                self.close()
                raise ReportsError(f"the part {self.part.mcap} has a message of unknown schema")
            yield Message(channel.topic, kind, m.log_time, m.publish_time, m.sequence, m.data)
            self._advance()

    def close(self) -> None:
        self._messages = iter(())
        self._next = None
        self.done = True
        self._file.close()


class OutputMerge:
    """``frames.parquet`` and ``annotated.mcap`` (in ``frames``' and ``mcap``'s ``.partial`` names until
    ``close``) from the parts, as they are ``add``-ed (see the module docstring)."""

    def __init__(
        self,
        slots: Sequence[Slot],
        frames: Path,
        mcap: Path,
        side: SideMessages,
        postproc: PostprocConfig,
        fusion: FusionConfig,
        reports: ReportsConfig,
        batch_rows: int = 16,
    ) -> None:
        self.rows = RowMerge(slots)
        self.side, self.reports, self.batch_rows = side, reports, batch_rows
        self.temporal = TemporalPass(postproc, fusion, reports)
        self.frames = ParquetFramesWriter(frames, reports)
        try:
            self.mcap = McapAnnotatedWriter(mcap, reports)
        except BaseException:
            _abandon(self.frames)
            raise
        self._messages: dict[int, _PartMessages] = {}  # by unit number: the parts whose rows are going out
        self._group: list[pa.Table] = []  # rows through the temporal pass, not yet a row group
        self._group_rows = 0
        self._fixes = 0  # GPS fixes written
        #: Messages written that are not the parts' (temporal, calibrations, GPS fixes).
        self.extra_messages = 0

    @property
    def rows_written(self) -> int:
        return self.frames.rows_written + self._group_rows

    @property
    def messages_written(self) -> int:
        return self.mcap.messages_written

    def add(self, part: Part) -> None:
        """Take a landed part and write every row (and its messages) that can go out now."""
        self.rows.add(part)
        pending: list[tuple[Part, pa.Table, int]] = []
        try:
            for item in self.rows.ready():
                pending.append(item)
                if len(pending) == self.batch_rows:
                    self._write(pending)
                    pending.clear()
            if pending:
                self._write(pending)
        except BaseException:
            self.abort()
            raise

    def _write(self, rows: Sequence[tuple[Part, pa.Table, int]]) -> None:
        table = _gather(rows)
        table, temporal = self.temporal.apply(table, messages=True)
        columns = {n: table.column(n).to_pylist() for n in SideMessages.COLUMNS}
        for k, (part, part_table, row) in enumerate(rows):
            self._write_fixes_before(columns["log_time_ns"][k])
            number = part.unit.number
            if number not in self._messages and part.unit.messages:
                self._messages[number] = _PartMessages(part)
            stream = self._messages.get(number)
            if stream is not None:
                self.mcap.write_messages(stream.of_frame(columns["frame_index"][k]))
                if row == part_table.num_rows - 1:  # the part's last row: its messages are all out
                    stream.close()
                    del self._messages[number]
            calibration = self.side.calibration({n: v[k] for n, v in columns.items()})
            extra = [*temporal[k], *([] if calibration is None else [calibration])]
            self.mcap.write_messages(extra)
            self.extra_messages += len(extra)
        self._group.append(table)
        self._group_rows += table.num_rows
        size = self.reports.table_row_group_rows
        while self._group_rows >= size:
            whole = pa.concat_tables(self._group)
            self.frames.write_table(whole.slice(0, size))
            rest = whole.slice(size)
            self._group, self._group_rows = ([rest] if rest.num_rows else []), rest.num_rows

    def _write_fixes_before(self, time_ns: int | None) -> None:
        fixes = self.side.fixes
        while self._fixes < len(fixes) and (time_ns is None or fixes[self._fixes].log_time <= time_ns):
            self.mcap.write_messages([fixes[self._fixes]])
            self._fixes += 1
            self.extra_messages += 1

    def close(self) -> tuple[int, int]:
        """End the merge once every part is in: the rows and messages written, the files in place."""
        try:
            if not self.rows.done:
                raise ReportsError(f"the merge was closed with units of work missing (of {self.rows.total})")
            self._write_fixes_before(None)
            if self._group:
                self.frames.write_table(pa.concat_tables(self._group))
                self._group, self._group_rows = [], 0
            rows, messages = self.frames.rows_written, self.mcap.messages_written
            self.frames.close()
            self.mcap.close()
        except BaseException:
            self.abort()
            raise
        return rows, messages

    def abort(self) -> None:
        """After a failure: the parts closed, the unfinished outputs deleted (a resume merges again)."""
        for stream in self._messages.values():
            stream.close()
        self._messages.clear()
        _abandon(self.frames)
        _abandon(self.mcap)


def _abandon(writer: ParquetFramesWriter | McapAnnotatedWriter) -> None:
    """Close a merge's output after a failure and delete it."""
    try:
        writer.abort()
    except (ReportsError, OSError):
        pass  # the failure being raised is the one to report
    finally:
        writer.partial_path.unlink(missing_ok=True)
