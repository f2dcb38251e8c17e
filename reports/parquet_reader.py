"""Reads ``frames.parquet`` back: scalar columns as a table, and the stored masks decoded to arrays.

``iter_masks`` is what "re-run fusion from the Parquet" builds on: it streams rows one row group at a
time, so a long drive never sits in memory.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ingest.frame import FrameInfo
from reports.errors import OutputReadError
from reports.image_codec import decode_image
from reports.parquet_schema import FRAMES_SCHEMA, PNG_COLUMNS, SCALAR_COLUMNS, SCHEMA_VERSION
from reports.row import INFO_COLUMNS, info_from_row


@dataclass(frozen=True, slots=True, eq=False, kw_only=True)
class StoredMasks(FrameInfo):
    """One row's ``FrameInfo`` and its masks as stored (None where the row has none)."""

    #: Whether mean shift clustered a sample of the lane pixels (None for failed rows).
    cluster_capped: bool | None = None
    #: ENet road mask, bool, at ENet's output size.
    enet_road: np.ndarray | None = None
    #: LaneNet binary argmax, uint8 0/1.
    lanenet_binary: np.ndarray | None = None
    #: LaneNet instances, uint8 cluster id + 1.
    lanenet_instances: np.ndarray | None = None
    #: The stored round(255 × C_M), uint8.
    confidence_u8: np.ndarray | None = None

    @property
    def confidence(self) -> np.ndarray | None:
        """C_M as float32 in [0, 1], quantised to 1/255 as stored."""
        return None if self.confidence_u8 is None else self.confidence_u8.astype(np.float32) / np.float32(255)


def open_frames(path: Path | str) -> pq.ParquetFile:
    """Open a ``frames.parquet`` written by this package, or say in one sentence why it is not one."""
    path = Path(path)
    if not path.is_file():
        raise OutputReadError(f"{path} does not exist")
    try:
        pf = pq.ParquetFile(path)
    except (OSError, pa.ArrowException) as exc:
        raise OutputReadError(f"{path} is not a readable Parquet file: {exc}") from exc
    meta = pf.schema_arrow.metadata or {}
    version = meta.get(b"roadconf.schema_version", b"").decode()
    if version != SCHEMA_VERSION:
        raise OutputReadError(
            f"{path} is not a frames.parquet of schema version {SCHEMA_VERSION} (found {version or 'none'})"
        )
    return pf


def read_scalars(path: Path | str, columns: Sequence[str] = SCALAR_COLUMNS) -> pa.Table:
    """The chosen non-image columns of every row (the report's input); PNG bytes are never read."""
    unknown = [c for c in columns if c not in FRAMES_SCHEMA.names]
    if unknown:
        raise OutputReadError(f"frames.parquet has no column {unknown[0]!r}")
    return open_frames(path).read(columns=list(columns))


def iter_masks(path: Path | str, batch_rows: int = 64) -> Iterator[StoredMasks]:
    """Every row's identity and decoded masks, in file order, one batch of rows in memory at a time."""
    pf = open_frames(path)
    columns = [*INFO_COLUMNS.values(), "cluster_capped", *PNG_COLUMNS]
    for batch in pf.iter_batches(batch_size=batch_rows, columns=columns):
        for row in batch.to_pylist():
            info = info_from_row(row)
            masks = {field: _decode(row[col], f"{col} of {info.key}") for col, field in PNG_COLUMNS.items()}
            enet, binary = masks["enet_road"], masks["lanenet_binary"]
            yield StoredMasks(
                **info.info_fields(),
                cluster_capped=row["cluster_capped"],
                enet_road=None if enet is None else enet != 0,
                lanenet_binary=None if binary is None else (binary != 0).view(np.uint8),
                lanenet_instances=masks["lanenet_instances"],
                confidence_u8=masks["confidence"],
            )


def _decode(data: bytes | None, what: str) -> np.ndarray | None:
    if data is None:
        return None
    arr = decode_image(data, what)
    if arr.ndim != 2 or arr.dtype != np.uint8:
        raise OutputReadError(f"{what} is not a single-channel 8-bit PNG")
    return arr
