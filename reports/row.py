"""What a ``FrameRecord`` becomes as a row: its scalar columns and its PNG-encoded masks.

Shared by the Parquet writer (all columns) and the MCAP ``T/stats`` message (the scalars).
"""

from __future__ import annotations

from typing import Any

from reports.image_codec import confidence_to_u8, encode_png, mask_to_u8
from reports.records import STAGES, FrameRecord


def scalar_row(rec: FrameRecord) -> dict[str, Any]:
    """The record's non-image columns; results are None when the frame failed (see ``parquet_schema``)."""
    ok = rec.ok
    row: dict[str, Any] = {
        "source": rec.source,
        "topic": rec.topic,
        "frame_index": int(rec.frame_index),
        "stamp_ns": int(rec.stamp_ns),
        "log_time_ns": int(rec.log_time_ns),
        "width": int(rec.width),
        "height": int(rec.height),
        "encoding": rec.encoding,
        "status": rec.status,
        "error": rec.error,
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
