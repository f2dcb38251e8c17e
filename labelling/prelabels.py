"""A frame's pre-labels, what a person corrects instead of drawing from nothing: the road where the
job's fused map is at least the threshold, and the lane source's lane polygons, in the frame's own
pixels and the labelling tools' coordinates (``labelling.shapes``).

The road is the stored map (``confidence_png``, at the output resolution) brought to the frame's size
by nearest neighbour, as ``roadconf eval road`` brings a map to a label's; C ≥ t is an 8-bit value of at
least ceil(255·t). The lanes are the job's own polygons as ``annotated.mcap`` draws them over
``T/image`` (its ``T/annotations``, one outline per region in ``region_source``'s order), moved by half
a pixel from the pixel centres they pass through to the tools' corner coordinates.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation

from labelling.shapes import Shape, mask_shapes
from reports.image_codec import map_at_size


@dataclass(frozen=True, slots=True)
class PreLabels:
    """One frame's pre-labels: its size, the road's regions, and the lanes' polygons (corner points)."""

    width: int
    height: int
    road: tuple[Shape, ...] = ()
    lanes: tuple[np.ndarray, ...] = ()


def threshold_level(threshold: float) -> int:
    """The 8-bit value from which C ≥ ``threshold`` (0.5 → 128)."""
    return int(min(255, max(1, np.ceil(threshold * 255.0 - 1e-9))))


def road_mask(confidence_u8: np.ndarray | None, size: tuple[int, int], threshold: float) -> np.ndarray:
    """Where the stored map says road at ``threshold``, at the frame's ``size`` (width, height)."""
    width, height = size
    if confidence_u8 is None:
        return np.zeros((height, width), bool)
    return map_at_size(confidence_u8, (height, width)) >= threshold_level(threshold)


def lane_polygons(
    annotations: ImageAnnotations | None, region_source: Sequence[str], lane_source: str | None
) -> tuple[np.ndarray, ...]:
    """The lane source's polygons among a frame's MCAP outlines; none when the outlines are not one per
    region (an MCAP of another run of the frame)."""
    if annotations is None or lane_source is None:
        return ()
    loops = [a for a in annotations.points if a.type == PointsAnnotation.LINE_LOOP]
    if len(loops) != len(region_source):
        return ()
    out = []
    for loop, source in zip(loops, region_source, strict=True):
        if source == lane_source and len(loop.points) >= 3:
            out.append(np.array([(p.x + 0.5, p.y + 0.5) for p in loop.points], np.float64))
    return tuple(out)


def prelabels(
    confidence_u8: np.ndarray | None,
    size: tuple[int, int],
    threshold: float,
    annotations: ImageAnnotations | None = None,
    region_source: Sequence[str] = (),
    lane_source: str | None = None,
) -> PreLabels:
    """A frame's pre-labels (see the module docstring)."""
    road = mask_shapes(road_mask(confidence_u8, size, threshold))
    lanes = lane_polygons(annotations, region_source, lane_source)
    return PreLabels(size[0], size[1], tuple(road), lanes)


__all__ = ["PreLabels", "lane_polygons", "prelabels", "road_mask", "threshold_level"]
