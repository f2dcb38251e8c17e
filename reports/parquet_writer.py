"""Streams ``FrameRecord`` rows into ``frames.parquet`` in row groups, as frames finish.

At most ``row_group_rows`` rows are held in memory. The file is written as ``frames.parquet.partial``,
flushed to the disk and renamed to its final name on ``close()``, so a reader (or a resumed job) never
sees a half-written file under the real name; ``abort()`` (or an exception inside ``with``) closes the
partial file readable and leaves it under the ``.partial`` name for inspection. ``write_table`` takes
rows that are already Arrow data (the merge of a job's parts) without a round trip through Python.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from reports.config import ReportsConfig
from reports.encoding import frame_row
from reports.errors import ReportsError
from reports.parquet_schema import FRAMES_SCHEMA, SCALAR_COLUMNS
from reports.partial_file import PartialFile
from reports.records import FrameRecord
from reports.text import display_text

_DICTIONARY_COLUMNS = ["drive", "source", "topic", "encoding", "frame_id", "status", "region_source"]
#: Bytes of a data page. The writer keeps each column's page buffer at the largest size it reached, so
#: Parquet's default (1 MiB) made a merge of full row groups peak a few MiB higher than one of fewer
#: (measured: 4.5 MiB more for 3,600 frames than for 1,200); 64 KiB pages keep it flat.
DATA_PAGE_BYTES = 64 * 1024


class ParquetFramesWriter(PartialFile):
    """``with ParquetFramesWriter(out / "frames.parquet", drive="campus") as w: w.write(record)``."""

    def __init__(self, path: Path | str, config: ReportsConfig | None = None, drive: str = "") -> None:
        self.config = config or ReportsConfig()
        self.rows_written = 0
        #: The ``drive`` column of every row written with ``write``/``write_row``.
        self.drive = display_text(drive)
        self._columns: dict[str, list[Any]] = {name: [] for name in FRAMES_SCHEMA.names}
        codec = self.config.parquet_compression
        compression = {name: (codec if name in SCALAR_COLUMNS else "none") for name in FRAMES_SCHEMA.names}
        try:
            self._begin(path)
            self._writer: pq.ParquetWriter | None = pq.ParquetWriter(
                self.partial_path,
                FRAMES_SCHEMA,
                compression=compression,
                use_dictionary=_DICTIONARY_COLUMNS,
                write_statistics=list(SCALAR_COLUMNS),
                data_page_size=DATA_PAGE_BYTES,
            )
        except (OSError, pa.ArrowException) as exc:
            raise ReportsError(f"cannot write {self.partial_path}: {exc}") from exc

    def write(self, record: FrameRecord) -> None:
        """Add one frame's row; a row group is written every ``row_group_rows`` rows."""
        self.write_row(frame_row(record, self.config))

    def write_row(self, row: dict[str, Any]) -> None:
        """Add one already-encoded row (all columns of ``FRAMES_SCHEMA``)."""
        if self._writer is None:
            raise ReportsError(f"{self.path} is already closed")
        for name, values in self._columns.items():
            values.append(self.drive if name == "drive" else row[name])
        if len(self._columns["source"]) >= self.config.row_group_rows:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows as one row group."""
        if self._writer is None or not self._columns["source"]:
            return
        batch = pa.RecordBatch.from_pydict(self._columns, schema=FRAMES_SCHEMA)
        for values in self._columns.values():
            values.clear()
        self._write_group(pa.Table.from_batches([batch]))

    def write_table(self, table: pa.Table) -> None:
        """Write rows of ``FRAMES_SCHEMA`` as they are, as one row group (after any buffered rows)."""
        if self._writer is None:
            raise ReportsError(f"{self.path} is already closed")
        self.flush()
        if table.num_rows:
            self._write_group(table.cast(FRAMES_SCHEMA))

    def _write_group(self, table: pa.Table) -> None:
        assert self._writer is not None
        try:
            self._writer.write_table(table, row_group_size=table.num_rows)
        except (OSError, pa.ArrowException) as exc:
            raise ReportsError(f"cannot write {self.partial_path}: {exc}") from exc
        self.rows_written += table.num_rows

    def _is_open(self) -> bool:
        return self._writer is not None

    def _finish(self) -> None:
        assert self._writer is not None
        try:
            self.flush()
        finally:
            writer, self._writer = self._writer, None
            try:
                writer.close()
            except (OSError, pa.ArrowException) as exc:
                raise ReportsError(f"cannot write {self.partial_path}: {exc}") from exc
