"""From fusion's result to a ``FrameRecord``: shared by the batch job and the fusion re-run."""

from __future__ import annotations

from typing import Any

import numpy as np

from fusion import FusedFrame, fuse_frame
from fusion.errors import FusionError
from postproc.errors import PostprocError
from reports.job_config import JobConfig
from reports.records import FrameRecord

FUSION_ERROR = "fusion_error"
#: Fusion statistics the record stores as they are (its map statistics it derives from the map).
_FROM_STATS = (
    "enet_regions", "lanenet_lines", "lanenet_lanes", "region_source", "region_area", "region_solidity",
    "region_weight", "over_lane_limit",
)  # fmt: skip


def fused_fields(fused: FusedFrame, width: int, height: int) -> dict[str, Any]:
    """The record fields fusion decides: the map, counts, region lists, flags and overlay geometry
    (in pixels of a ``width``×``height`` input image)."""
    outlines, lines, polygons = fused.geometry_at(width, height)
    row = fused.stats.as_row()
    return {
        "confidence": fused.confidence,
        **{name: row[name] for name in _FROM_STATS},
        "road_outlines": outlines,
        "lane_lines": lines,
        "lane_polygons": polygons,
    }


def fused_record(
    base: FrameRecord,
    enet_road: np.ndarray,
    lanenet_binary: np.ndarray,
    lanenet_instances: np.ndarray,
    cluster_capped: bool,
    config: JobConfig,
) -> FrameRecord:
    """``base`` (identity, image, earlier timings) with the masks and fusion's results added; a frame
    whose masks fusion refuses becomes a ``fusion_error`` row."""
    try:
        fused = fuse_frame(enet_road, lanenet_instances, config.postproc, config.fusion)
    except (FusionError, PostprocError) as exc:
        return base.failed(FUSION_ERROR, str(exc))
    return FrameRecord(
        source=base.source,
        topic=base.topic,
        frame_index=base.frame_index,
        stamp_ns=base.stamp_ns,
        log_time_ns=base.log_time_ns,
        width=base.width,
        height=base.height,
        encoding=base.encoding,
        image=base.image,
        enet_road=enet_road,
        lanenet_binary=lanenet_binary,
        lanenet_instances=lanenet_instances,
        cluster_capped=cluster_capped,
        timings_ms={**base.timings_ms, **fused.timings_ms},
        **fused_fields(fused, base.width, base.height),
    )
