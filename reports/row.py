"""What a ``FrameRecord`` becomes as a row: its scalar columns and its PNG-encoded masks, and the one
mapping between a frame's ``FrameInfo`` and its identity columns.

Shared by the Parquet writer (all columns), its reader, the report and the MCAP ``T/stats`` message
(the scalars).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from ingest.frame import FRAME_INFO_FIELDS, FrameInfo
from reports.image_codec import confidence_to_u8, encode_png, mask_to_u8
from reports.records import STAGES, FrameRecord
from reports.text import display_text, raw_bytes

#: The column of each ``FrameInfo`` field: the same name, but ``index`` is ``frame_index`` in a table.
INFO_COLUMNS: dict[str, str] = {n: "frame_index" if n == "index" else n for n in FRAME_INFO_FIELDS}
#: The columns ``info_from_row`` reads: the ``FrameInfo`` ones and the source's exact bytes.
IDENTITY_COLUMNS: tuple[str, ...] = (*INFO_COLUMNS.values(), "source_bytes")


def info_row(info: FrameInfo) -> dict[str, Any]:
    """A frame's identity and status as columns (numpy scalars as plain Python values), its texts as
    valid Unicode and its source's exact bytes in ``source_bytes`` when they are not UTF-8."""
    values = {column: getattr(info, name) for name, column in INFO_COLUMNS.items()}
    row = {k: v.item() if isinstance(v, np.generic) else v for k, v in values.items()}
    row = {k: display_text(v) if isinstance(v, str) else v for k, v in row.items()}
    row["source_bytes"] = raw_bytes(info.source)
    return row


def info_from_row(row: Mapping[str, Any]) -> FrameInfo:
    """The ``FrameInfo`` of a row read back (a dict holding at least the identity columns); a source
    given as bytes (``source_bytes``) comes back as the path it was."""
    info = {name: row[column] for name, column in INFO_COLUMNS.items()}
    if row.get("source_bytes") is not None:
        info["source"] = os.fsdecode(row["source_bytes"])
    return FrameInfo(**info)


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
        "algorithm_regions": list(rec.algorithm_regions.items()) if ok else None,
        "agreement_iou": list(rec.agreement_iou.items()) if ok else None,
        "agreement_min": rec.agreement_min if ok else None,
        "disagreement_mean": rec.disagreement_mean if ok else None,
        "confidence_mean": rec.confidence_mean if ok else None,
        "confidence_nonzero": rec.confidence_nonzero if ok else None,
        "has_map": rec.has_map if ok else None,
        "over_lane_limit": bool(rec.over_lane_limit) if ok else None,
        "ego_lane": rec.ego_lane if ok else None,
        "line_fit": [list(c) for c in rec.line_fit] if ok else None,
        "line_rows": [list(r) for r in rec.line_rows] if ok else None,
        "lane_track_ids": None,  # the temporal pass's, once the drive's units have landed
        "lanes_held": None,
        "confidence_temporal_mean": None,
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
        "confidence_temporal_png": None,  # the temporal pass's
    }
