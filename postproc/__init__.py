"""Post-processing of the networks' masks: binarise, clear the top, remove small blobs, sort lane lines,
build lane polygons and road regions.

Every step is a pure function over numpy arrays (paper, section 3.4): ``masks`` (steps 1-3),
``lines`` and ``polygons`` (LaneNet's lanes), ``region`` (ENet's road regions); ``pipeline`` chains
them the way the batch job runs them.
"""

from postproc.config import PostprocConfig
from postproc.errors import PostprocConfigError, PostprocError, PostprocInputError
from postproc.lines import LaneLine, sort_lines
from postproc.masks import (
    as_road_mask,
    clear_top,
    horizon_rows,
    remove_small_blobs,
    remove_small_instance_blobs,
    road_mask,
)
from postproc.pipeline import LaneResult, clean_instances, clean_road, enet_regions, lanenet_lanes
from postproc.polygons import LanePolygon, fill_polygon, lane_polygons
from postproc.region import Region, outline_of, road_regions

__all__ = [
    "LaneLine",
    "LanePolygon",
    "LaneResult",
    "PostprocConfig",
    "PostprocConfigError",
    "PostprocError",
    "PostprocInputError",
    "Region",
    "as_road_mask",
    "clean_instances",
    "clean_road",
    "clear_top",
    "enet_regions",
    "fill_polygon",
    "horizon_rows",
    "lane_polygons",
    "lanenet_lanes",
    "outline_of",
    "remove_small_blobs",
    "remove_small_instance_blobs",
    "road_mask",
    "road_regions",
    "sort_lines",
]
