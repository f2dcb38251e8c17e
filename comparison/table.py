"""``compare.parquet``: one row per frame of both runs (or of one of them), written a row group at a time
under a ``.partial`` name and renamed once complete (``reports.partial_file``). Its columns:

- ``drive``, ``topic``, ``frame_index``, ``stamp_ns``: the frame (its key); ``file``: its file;
- ``in_runs``: ``both``, ``a`` or ``b`` (a frame in one run only has no deltas);
- ``status_a``, ``status_b``: its status in each run; ``status_change``: ``""`` or ``ok→decode_error``;
- ``mean_abs_delta_c``: mean |C_B − C_A| over the frame (null unless it is ok in both);
- ``changed_share``: the share of its pixels whose C moved by more than 0.25;
- ``iou_c_half``: IoU of C ≥ 0.5 between A and B;
- ``lanes_a``, ``lanes_b``, ``delta_lanes``: LaneNet's lanes in each run, and B − A;
- ``delta_regions``: regions per algorithm, B − A (map; 0 for an algorithm a run lacks);
- ``delta_agreement_min``: B's ``agreement_min`` − A's (null where either is);
- ``f_a``, ``f_b``, ``delta_f``: with labels, each run's F at its own pooled MaxF threshold, and B − A.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from reports.errors import ReportsError
from reports.partial_file import PartialFile

COMPARE_PARQUET = "compare.parquet"
SCHEMA_VERSION = "1"

COMPARE_SCHEMA = pa.schema(
    [
        pa.field("drive", pa.string()),
        pa.field("topic", pa.string()),
        pa.field("frame_index", pa.int64()),
        pa.field("stamp_ns", pa.int64()),
        pa.field("file", pa.string()),
        pa.field("in_runs", pa.string()),
        pa.field("status_a", pa.string()),
        pa.field("status_b", pa.string()),
        pa.field("status_change", pa.string()),
        pa.field("mean_abs_delta_c", pa.float64()),
        pa.field("changed_share", pa.float64()),
        pa.field("iou_c_half", pa.float64()),
        pa.field("lanes_a", pa.int32()),
        pa.field("lanes_b", pa.int32()),
        pa.field("delta_lanes", pa.int32()),
        pa.field("delta_regions", pa.map_(pa.string(), pa.int32())),
        pa.field("delta_agreement_min", pa.float64()),
        pa.field("f_a", pa.float64()),
        pa.field("f_b", pa.float64()),
        pa.field("delta_f", pa.float64()),
    ],
    metadata={"roadconf.compare_schema_version": SCHEMA_VERSION},
)
#: Rows a row group holds.
GROUP_ROWS = 1024


class CompareTableWriter(PartialFile):
    """``with CompareTableWriter(path) as w: w.write_row(row)``; rows are dicts of ``COMPARE_SCHEMA``'s
    columns (a missing one is null)."""

    def __init__(self, path: Path | str) -> None:
        self._rows: list[dict[str, Any]] = []
        self.rows_written = 0
        try:
            self._begin(path)
            self._writer: pq.ParquetWriter | None = pq.ParquetWriter(
                self.partial_path, COMPARE_SCHEMA, compression="zstd"
            )
        except OSError as exc:
            raise ReportsError(f"cannot write {self.path}: {exc.strerror or exc}") from exc

    def write_row(self, row: dict[str, Any]) -> None:
        self._rows.append(row)
        if len(self._rows) >= GROUP_ROWS:
            self._flush()

    def write_table(self, table: pa.Table) -> None:
        """Rows already in ``COMPARE_SCHEMA`` (a drive's table copied into a fleet's)."""
        self._flush()
        assert self._writer is not None
        self._writer.write_table(table.cast(COMPARE_SCHEMA))
        self.rows_written += table.num_rows

    def _flush(self) -> None:
        if not self._rows or self._writer is None:
            return
        columns = {f.name: [r.get(f.name) for r in self._rows] for f in COMPARE_SCHEMA}
        try:
            self._writer.write_table(pa.Table.from_pydict(columns, schema=COMPARE_SCHEMA))
        except OSError as exc:
            raise ReportsError(f"cannot write {self.path}: {exc.strerror or exc}") from exc
        self.rows_written += len(self._rows)
        self._rows = []

    def _is_open(self) -> bool:
        return self._writer is not None

    def _finish(self) -> None:
        self._flush()
        assert self._writer is not None
        writer, self._writer = self._writer, None
        try:
            writer.close()
        except OSError as exc:
            raise ReportsError(f"cannot write {self.path}: {exc.strerror or exc}") from exc
