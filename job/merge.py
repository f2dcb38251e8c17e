"""Merging a job's part files into ``frames.parquet`` and ``annotated.mcap``, streaming.

Every job, resumed or not, ends here, so a resumed job's outputs are an uninterrupted one's by
construction: the same parts, merged in an order that depends on their content and unit numbers only.

- Rows: inputs in the drive's order; within an input, the topics' rows merged by record time (ties by
  topic name, then frame index): the record order of the bag. At most one part per topic is read at a
  time, and rows go out in row groups of ``table_row_group_rows``.
- Messages: all parts merged by log time (ties by unit number, then by the part's own log-time order),
  so the file is in log-time order, as Foxglove likes it. A part is opened only once the merge reaches
  its first message time, so the parts open at once are those that overlap in time (about one per
  camera topic), not the whole drive.
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from itertools import groupby
from pathlib import Path
from typing import Any, Protocol

import pyarrow as pa
import pyarrow.parquet as pq
from mcap.reader import make_reader

from job.manifest import UnitDone
from job.temporal_pass import TemporalPass
from reports.config import ReportsConfig
from reports.errors import ReportsError
from reports.mcap_writer import SCHEMA_KINDS, McapAnnotatedWriter
from reports.parquet_writer import ParquetFramesWriter


@dataclass(frozen=True, slots=True)
class Part:
    """A landed unit and its two files."""

    unit: UnitDone
    frames: Path
    mcap: Path


# -- rows -----------------------------------------------------------------------------------------------


def _topic_rows(parts: Sequence[Part]) -> Iterator[tuple[tuple[int, str, int], pa.Table, int]]:
    """(sort key, table, row) of one topic's parts, in unit order, one part in memory at a time."""
    for part in sorted(parts, key=lambda p: p.unit.start):
        try:
            table = pq.ParquetFile(part.frames).read(use_threads=False)  # not the dataset API: a flat peak
        except (OSError, pa.ArrowException) as exc:
            raise ReportsError(f"cannot read the part {part.frames}: {exc}") from exc
        times = table.column("log_time_ns").to_pylist()
        indices = table.column("frame_index").to_pylist()
        topic = part.unit.topic
        for row in range(table.num_rows):
            yield (times[row], topic, indices[row]), table, row


def merged_rows(parts: Sequence[Part]) -> Iterator[tuple[pa.Table, int]]:
    """(table, row) of every row of ``parts`` in the output order (see the module docstring)."""
    by_number = sorted(parts, key=lambda p: p.unit.number)
    sources = list(dict.fromkeys(p.unit.source for p in by_number))  # units are numbered source by source
    for source in sources:
        mine = [p for p in by_number if p.unit.source == source]
        topics = sorted({p.unit.topic for p in mine})
        streams = [_topic_rows([p for p in mine if p.unit.topic == t]) for t in topics]
        for _, table, row in heapq.merge(*streams, key=lambda item: item[0]):
            yield table, row


def _gather(rows: list[tuple[pa.Table, int]]) -> pa.Table:
    """One table of the given rows, taken as runs of consecutive rows of the same part."""
    pieces = []
    for _, run in groupby(enumerate(rows), key=lambda item: (id(item[1][0]), item[1][1] - item[0])):
        run = list(run)
        table, first = run[0][1]
        pieces.append(table.slice(first, len(run)))
    return pa.concat_tables(pieces)


def merge_frames(
    parts: Sequence[Part], dest: Path, config: ReportsConfig, temporal: TemporalPass | None = None
) -> int:
    """Write ``dest`` (``frames.parquet``) from the parts' rows, through ``temporal`` (which is closed
    with it) when given; returns the rows written."""
    writer = ParquetFramesWriter(dest, config)

    def write(rows: list[tuple[pa.Table, int]]) -> None:
        table = _gather(rows)
        writer.write_table(table if temporal is None else temporal.apply(table))

    try:
        pending: list[tuple[pa.Table, int]] = []
        for item in merged_rows(parts):
            pending.append(item)
            if len(pending) == config.table_row_group_rows:
                write(pending)
                pending.clear()
        if pending:
            write(pending)
        rows = writer.rows_written
        writer.close()
        if temporal is not None:
            temporal.close()
    except BaseException:
        _abandon(writer)
        if temporal is not None:
            temporal.abort()
        raise
    return rows


class WrittenMessages(Protocol):
    """What wrote an MCAP of messages: how many, and their first and last log time."""

    @property
    def messages_written(self) -> int: ...

    @property
    def time_range(self) -> tuple[int, int] | None: ...


def extra_part(written: WrittenMessages, path: Path, number: int) -> Part:
    """Messages written after the units (the temporal pass's, the drive's other topics') as one more
    part of the merge of messages, numbered ``number`` (after every unit's)."""
    done = UnitDone(
        number=number, source="", topic="", start=0, stop=0, rows=0, status_counts={}, cluster_capped=0,
        messages=written.messages_written, time_range=written.time_range, parquet_bytes=0,
        mcap_bytes=path.stat().st_size if path.exists() else 0,
    )  # fmt: skip
    return Part(done, path, path)


# -- messages -------------------------------------------------------------------------------------------


class _PartMessages:
    """One part's messages in log-time order, read lazily; its file is closed once they are all read
    (a drive of 100,000 frames has more parts than a process may hold files open)."""

    def __init__(self, part: Part) -> None:
        self.part = part
        self._file = open(part.mcap, "rb")  # noqa: SIM115 (closed when read, or by the merge on failure)
        self._messages = make_reader(self._file, validate_crcs=True).iter_messages(log_time_order=True)
        self.count = 0

    def next(self) -> tuple[Any, Any, Any] | None:
        try:
            item = next(self._messages, None)
        except Exception as exc:  # the mcap reader reports damage as several exception types
            self.close()
            raise ReportsError(f"cannot read the part {self.part.mcap}: {exc}") from exc
        if item is None:
            self.close()
        self.count += item is not None
        return item

    def close(self) -> None:
        self._messages = iter(())
        self._file.close()


def merge_annotated(parts: Sequence[Part], dest: Path, config: ReportsConfig) -> int:
    """Write ``dest`` (``annotated.mcap``) from the parts' messages in log-time order; returns how many."""
    writer = McapAnnotatedWriter(dest, config)
    current: dict[int, tuple[_PartMessages, Any]] = {}  # the parts open, by unit number
    try:
        waiting = deque(
            sorted(
                (p for p in parts if p.unit.messages and p.unit.time_range is not None),
                key=lambda p: (p.unit.time_range[0], p.unit.number),  # type: ignore[index]
            )
        )
        heap: list[tuple[int, int, int]] = []

        def advance(stream: _PartMessages) -> None:
            item = stream.next()
            if item is not None:
                number = stream.part.unit.number
                current[number] = (stream, item)
                heapq.heappush(heap, (item[2].log_time, number, stream.count))

        while heap or waiting:
            while waiting and (not heap or waiting[0].unit.time_range[0] <= heap[0][0]):  # type: ignore[index]
                advance(_PartMessages(waiting.popleft()))
            if not heap:
                continue
            _, number, _ = heapq.heappop(heap)
            stream, (schema, channel, message) = current.pop(number)
            kind = SCHEMA_KINDS.get(schema.name if schema is not None else "")
            if kind is None:
                stream.close()
                raise ReportsError(f"the part {stream.part.mcap} has a message of unknown schema")
            m = message
            writer.write_message(channel.topic, kind, m.log_time, m.publish_time, m.sequence, m.data)
            advance(stream)
        count = writer.messages_written
        writer.close()
    except BaseException:
        for stream, _ in current.values():
            stream.close()
        _abandon(writer)
        raise
    return count


def _abandon(writer: ParquetFramesWriter | McapAnnotatedWriter) -> None:
    """Close a merge's output after a failure and delete it: a resume merges again from the parts."""
    try:
        writer.abort()
    except (ReportsError, OSError):
        pass  # the failure being raised is the one to report
    finally:
        writer.partial_path.unlink(missing_ok=True)
