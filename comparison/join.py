"""Two runs' rows of one drive, paired by the frame's key (topic, frame index, stamp), streamed.

A's rows are read in A's order, a batch at a time; each finds B's row of the same key through an index
of B's keys (the keys alone are held, never the maps) and B's row group, read once and kept while it
is in use: two runs of the same drive list their frames in the same order, so each of B's row groups
is read once. B's frames that A lacks come last, in B's order.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from reports.parquet_reader import open_frames

KEY_COLUMNS = ("topic", "frame_index", "stamp_ns")
Key = tuple[str, int, int]
Row = dict[str, Any]
_BATCH_ROWS = 256
_GROUPS_KEPT = 2


def row_key(row: Row) -> Key:
    return (row["topic"], int(row["frame_index"]), int(row["stamp_ns"]))


class _Lookup:
    """B's rows by key, a row group in memory at a time."""

    def __init__(self, pf: pq.ParquetFile, columns: Sequence[str]) -> None:
        self.pf, self.columns = pf, list(columns)
        self.where: dict[Key, tuple[int, int]] = {}
        for group in range(pf.num_row_groups):
            keys = pf.read_row_group(group, columns=list(KEY_COLUMNS)).to_pydict()
            for offset, key in enumerate(
                zip(keys["topic"], keys["frame_index"], keys["stamp_ns"], strict=True)
            ):
                self.where.setdefault((key[0], int(key[1]), int(key[2])), (group, offset))
        self._groups: OrderedDict[int, list[Row]] = OrderedDict()
        self.found: set[Key] = set()

    def get(self, key: Key) -> Row | None:
        place = self.where.get(key)
        if place is None:
            return None
        group, offset = place
        rows = self._groups.get(group)
        if rows is None:
            rows = self.pf.read_row_group(group, columns=self.columns).to_pylist()
            self._groups[group] = rows
            while len(self._groups) > _GROUPS_KEPT:
                self._groups.popitem(last=False)
        self.found.add(key)
        return rows[offset]


def joined_rows(
    path_a: Path, path_b: Path, columns: Sequence[str]
) -> Iterator[tuple[Row | None, Row | None]]:
    """``(row_a, row_b)`` of every frame of either run, ``columns`` of each (the key's among them);
    ``None`` for the run that lacks the frame. A frame listed twice in a run is paired once."""
    columns = list(dict.fromkeys([*KEY_COLUMNS, *columns]))
    pf_a, pf_b = open_frames(path_a), open_frames(path_b)
    lookup = _Lookup(pf_b, columns)
    seen: set[Key] = set()
    for batch in pf_a.iter_batches(batch_size=_BATCH_ROWS, columns=columns):
        for row in batch.to_pylist():
            key = row_key(row)
            if key in seen:
                continue
            seen.add(key)
            yield row, lookup.get(key)
    missing = set(lookup.where) - lookup.found
    if not missing:
        return
    for batch in pf_b.iter_batches(batch_size=_BATCH_ROWS, columns=columns):
        for row in batch.to_pylist():
            key = row_key(row)
            if key in missing:
                missing.discard(key)
                yield None, row
