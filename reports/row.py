"""What a ``FrameRecord`` becomes as a row: its scalar columns and its PNG-encoded masks, and the one
mapping between a frame's ``FrameInfo`` and its identity columns.

Shared by the Parquet writer (all columns), its reader, the report and the MCAP ``T/stats`` message
(the scalars).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ingest.frame import FRAME_INFO_FIELDS, FrameInfo
from reports.image_codec import confidence_to_u8, encode_png, mask_to_u8
from reports.records import STAGES, FrameRecord

#: The column of each ``FrameInfo`` field: the same name, but ``index`` is ``frame_index`` in a table.
INFO_COLUMNS: dict[str, str] = {n: "frame_index" if n == "index" else n for n in FRAME_INFO_FIELDS}


def info_row(info: FrameInfo) -> dict[str, Any]:
    """A frame's identity and status as columns (numpy scalars as plain Python values)."""
    values = {column: getattr(info, name) for name, column in INFO_COLUMNS.items()}
    return {k: v.item() if isinstance(v, np.generic) else v for k, v in values.items()}


def info_from_row(row: Mapping[str, Any]) -> FrameInfo:
    """The ``FrameInfo`` of a row read back (a dict holding at least the identity columns)."""
    return FrameInfo(**{name: row[column] for name, column in INFO_COLUMNS.items()})


def scalar_row(rec: FrameRecord) -> dict[str, Any]:
    """The record's non-image columns; results are None when the frame failed (see ``parquet_schema``)."""
    ok = rec.ok
    row: dict[str, Any] = {
        **info_row(rec),
        "enet_regions": int(rec.enet_regions) if ok else None,
        "lanenet_lines": int(rec.lanenet_lines) if ok else None,
        "lanenet_lanes": int(rec.lanenet_lanes) if ok else None,
        "region_source": list(rec.region_source) if ok else None,
        "region_area": [int(a) for a in rec.region_area] if ok else None,
        "region_solidity": [float(s) for s in rec.region_solidity] if ok else None,
        "region_weight": [float(w) for w in rec.region_weight] if ok else None,
        "confidence_mean": rec.confidence_mean if ok else None,
        "confidence_nonzero": rec.confidence_nonzero if ok else None,
        "has_map": rec.has_map if ok else None,
        "over_lane_limit": bool(rec.over_lane_limit) if ok else None,
        "cluster_capped": bool(rec.cluster_capped) if ok else None,
        "warm_up": bool(rec.warm_up),
    }
    for stage in STAGES:
        value = rec.timings_ms.get(stage)
        row[f"t_{stage}_ms"] = None if value is None else float(value)
    return row


def png_row(rec: FrameRecord, compression: int = 1) -> dict[str, bytes | None]:
    """The four mask columns as PNG bytes (None where the record has no such mask); the two binary masks
    as 1-bit PNGs."""

    def png(mask: Any, convert: Any, bilevel: bool = False) -> bytes | None:
        return None if mask is None else encode_png(convert(mask), compression, bilevel)

    return {
        "enet_road_png": png(rec.enet_road, mask_to_u8, bilevel=True),
        "lanenet_binary_png": png(rec.lanenet_binary, mask_to_u8, bilevel=True),
        "lanenet_instances_png": png(rec.lanenet_instances, lambda m: m),
        "confidence_png": png(rec.confidence, confidence_to_u8),
    }
