"""Reads ``frames.parquet`` back: scalar columns as a table, and the stored masks decoded to arrays.

``iter_masks`` is what "re-run fusion from the Parquet" builds on: it streams rows one row group at a
time, so a long drive never sits in memory. A Parquet file may come from anywhere, so its masks are
untrusted: each PNG's declared size is read from its header before it is decoded, and the masks of a
row must have the networks' sizes (given, or those of the first good row); a row whose masks fail
comes out as a failed row saying why (``decode_error``, ``bad_size``), never decoded beyond the limit.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from common import status
from inference.meta import ENET, LANENET
from ingest.config import DEFAULT_MAX_PIXELS
from ingest.frame import FrameInfo
from ingest.image_header import png_size
from reports.errors import OutputReadError
from reports.image_codec import decode_image
from reports.parquet_schema import FRAMES_SCHEMA, PNG_COLUMNS, SCALAR_COLUMNS, SCHEMA_VERSION
from reports.row import IDENTITY_COLUMNS, info_from_row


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
    problem = schema_problem(pf.schema_arrow)
    if problem:
        raise OutputReadError(f"{path} is not a frames.parquet of schema version {SCHEMA_VERSION}: {problem}")
    return pf


def schema_problem(schema: pa.Schema) -> str:
    """How a table's columns differ from ``FRAMES_SCHEMA``'s (names, order and types); "" when they do
    not: a file that says it is ours but was edited (a column dropped or retyped) is not read as ours."""
    want = [(f.name, f.type) for f in FRAMES_SCHEMA]
    got = [(f.name, f.type) for f in schema]
    if got == want:
        return ""
    missing = [name for name, _ in want if name not in schema.names]
    if missing:
        return f"it has no column {missing[0]}"
    extra = [name for name, _ in got if name not in FRAMES_SCHEMA.names]
    if extra:
        return f"it has a column {extra[0]} of no frames.parquet"
    for name, kind in got:
        wanted = FRAMES_SCHEMA.field(name).type
        if kind != wanted:
            return f"its column {name} is {kind}, not {wanted}"
    return "its columns are not in the order of a frames.parquet"


def read_scalars(path: Path | str, columns: Sequence[str] = SCALAR_COLUMNS) -> pa.Table:
    """The chosen non-image columns of every row; PNG bytes are never read. (The report reads them a
    batch at a time instead, ``scalar_batches``.)"""
    _check_columns(columns)
    return open_frames(path).read(columns=list(columns))


def scalar_batches(
    path: Path | str, columns: Sequence[str] = SCALAR_COLUMNS, batch_rows: int = 1024
) -> Iterator[pa.RecordBatch]:
    """The chosen non-image columns, ``batch_rows`` rows at a time, in file order: what the report and
    a fleet's table read, in memory that does not grow with the drive."""
    _check_columns(columns)
    yield from open_frames(path).iter_batches(batch_size=batch_rows, columns=list(columns))


def _check_columns(columns: Sequence[str]) -> None:
    unknown = [c for c in columns if c not in FRAMES_SCHEMA.names]
    if unknown:
        raise OutputReadError(f"frames.parquet has no column {unknown[0]!r}")


#: The networks whose output size each stored mask has.
MASK_NETWORK: dict[str, str] = {
    "enet_road": ENET,
    "lanenet_binary": LANENET,
    "lanenet_instances": LANENET,
}


class _BadMasks(Exception):
    def __init__(self, kind: str, why: str) -> None:
        super().__init__(why)
        self.kind = kind


def iter_masks(
    path: Path | str,
    batch_rows: int = 64,
    network_sizes: Mapping[str, tuple[int, int]] | None = None,
) -> Iterator[StoredMasks]:
    """Every row's identity and decoded masks, in file order, one batch of rows in memory at a time.

    ``network_sizes`` (width, height by network, ``"enet"`` and ``"lanenet"``: a run.json's checkpoints
    say) is what the masks must measure; without it, the first good row's sizes are."""
    pf = open_frames(path)
    columns = [*IDENTITY_COLUMNS, "cluster_capped", *PNG_COLUMNS]
    sizes: dict[str, tuple[int, int]] = {k: (int(w), int(h)) for k, (w, h) in (network_sizes or {}).items()}
    for batch in pf.iter_batches(batch_size=batch_rows, columns=columns):
        for row in batch.to_pylist():
            info = info_from_row(row)
            try:
                masks = {field: _decode(row[col], col) for col, field in PNG_COLUMNS.items()}
                _check_sizes(masks, sizes)
            except _BadMasks as bad:
                fields = {**info.info_fields(), "status": bad.kind, "error": f"the stored {bad}"}
                yield StoredMasks(**fields)
                continue
            enet, binary = masks["enet_road"], masks["lanenet_binary"]
            yield StoredMasks(
                **info.info_fields(),
                cluster_capped=row["cluster_capped"],
                enet_road=None if enet is None else enet != 0,
                lanenet_binary=None if binary is None else (binary != 0).view(np.uint8),
                lanenet_instances=masks["lanenet_instances"],
                confidence_u8=masks["confidence"],
            )


def _decode(data: bytes | None, column: str) -> np.ndarray | None:
    if data is None:
        return None
    size = png_size(data)
    if size is None:
        raise _BadMasks(status.DECODE_ERROR, f"{column} is not a PNG ({len(data)} bytes)")
    if size[0] * size[1] > DEFAULT_MAX_PIXELS:
        raise _BadMasks(status.BAD_SIZE, f"{column} declares {size[0]}x{size[1]} pixels, more than any frame")
    try:
        arr = decode_image(data, column)
    except OutputReadError as exc:
        raise _BadMasks(status.DECODE_ERROR, str(exc).removeprefix("the stored ")) from None
    if arr.ndim != 2 or arr.dtype != np.uint8:
        raise _BadMasks(status.DECODE_ERROR, f"{column} is not a single-channel 8-bit PNG")
    return arr


def stored_map(data: bytes | None, column: str) -> np.ndarray | None:
    """A stored single-channel PNG of a row (a map, a mask) decoded under the same guard as
    ``iter_masks``'s (its size read from its header first); ``OutputReadError`` saying why it is not
    one, None for a null."""
    try:
        return _decode(data, column)
    except _BadMasks as bad:
        raise OutputReadError(f"the stored {bad}") from None


def _check_sizes(masks: Mapping[str, np.ndarray | None], sizes: dict[str, tuple[int, int]]) -> None:
    """Each network's masks at its output size; the first good row sets the sizes not given."""
    for field, network in MASK_NETWORK.items():
        mask = masks[field]
        if mask is None:
            continue
        got = (mask.shape[1], mask.shape[0])
        want = sizes.setdefault(network, got)
        if got != want:
            raise _BadMasks(
                status.BAD_SIZE,
                f"{field} mask is {got[0]}x{got[1]}, not the {want[0]}x{want[1]} of {network}'s output",
            )
