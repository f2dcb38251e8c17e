"""The post-processing of each network's output, start to end, as the batch job runs it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from inference.meta import ENET, LANENET
from postproc.config import DEFAULT_POSTPROC, PostprocConfig
from postproc.lane_fit import LineFit, ego_lane, fit_line
from postproc.lines import LaneLine, sort_lines
from postproc.masks import (
    as_road_mask,
    check_instance_map,
    clear_top,
    remove_small_blobs,
    remove_small_instance_blobs,
)
from postproc.off_road_lanes import keep_on_road
from postproc.polygons import LanePolygon, lane_polygons
from postproc.region import Region, road_regions
from postproc.robust_lanes import curved_polygons, robust_lines


def clean_road(road: np.ndarray, config: PostprocConfig = DEFAULT_POSTPROC) -> np.ndarray:
    """ENet's road mask (bool or 0/1) with the top cleared and small blobs removed, at its resolution."""
    road = as_road_mask(road)
    road = clear_top(road, config.horizon_fraction)
    return remove_small_blobs(road, config.min_blob_pixels(road.shape), config.connectivity)


def clean_instances(instances: np.ndarray, config: PostprocConfig = DEFAULT_POSTPROC) -> np.ndarray:
    """LaneNet's instance map with the top cleared and each line's small fragments removed."""
    instances = check_instance_map(instances)
    instances = clear_top(instances, config.horizon_fraction)
    min_pixels = config.min_blob_pixels(instances.shape)
    return remove_small_instance_blobs(instances, min_pixels, config.connectivity)


def enet_regions(
    road: np.ndarray, config: PostprocConfig = DEFAULT_POSTPROC, source: str = ENET
) -> list[Region]:
    """ENet's road representation: the connected regions of its cleaned road mask, largest first.

    Same result as ``road_regions(clean_road(road, config))``, with one labelling pass instead of two.
    """
    road = clear_top(as_road_mask(road), config.horizon_fraction)
    min_pixels = config.min_blob_pixels(road.shape)
    return road_regions(road, source=source, connectivity=config.connectivity, min_pixels=min_pixels)


@dataclass(frozen=True, slots=True, eq=False)
class LaneResult:
    """LaneNet's output after post-processing: the cleaned map, its lines left to right with their
    fits, the lanes, and ``ego``, the index among the lanes of the vehicle's own (None: not found)."""

    instances: np.ndarray
    lines: list[LaneLine]
    polygons: list[LanePolygon]
    fits: list[LineFit]
    ego: int | None

    def regions(self, source: str = LANENET) -> list[Region]:
        """LaneNet's road representation: its lane polygons, left to right."""
        return [polygon.to_region(source) for polygon in self.polygons]


def lanenet_lanes(
    instances: np.ndarray, config: PostprocConfig = DEFAULT_POSTPROC, road: np.ndarray | None = None
) -> LaneResult:
    """Clean LaneNet's instance map, find its lines left to right and build the lane polygons, by
    ``config.lane_method``: ``"paper"`` (centroid order, four-corner polygons, exactly the paper's)
    or ``"robust"`` (``postproc.robust_lanes``; given ENet's ``road``, outer lanes it sees none of as
    road are dropped with the lines beyond them, ``postproc.off_road_lanes``). Both fit every line,
    for its columns and tracking."""
    cleaned = clean_instances(instances, config)
    if config.lane_method == "paper":
        lines = sort_lines(cleaned)
        fits = [fit_line(line.xs, line.ys, config.lane_fit_degree) for line in lines]
        polygons = lane_polygons(lines, cleaned.shape)
    else:
        lines, fits = robust_lines(cleaned, config.lane_fit_degree)
        polygons = curved_polygons(fits, cleaned.shape)
        if road is not None and polygons:
            kept, polygons = keep_on_road(len(lines), polygons, as_road_mask(road), config.off_road_share)
            lines, fits = [lines[k] for k in kept], [fits[k] for k in kept]
    ego = ego_lane([(fits[p.left], fits[p.right]) for p in polygons], cleaned.shape)
    return LaneResult(instances=cleaned, lines=lines, polygons=polygons, fits=fits, ego=ego)
