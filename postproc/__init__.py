"""Post-processing of the networks' masks: binarise, clear the top, remove small blobs, sort lane lines.

Every step is a pure function over numpy arrays (paper, section 3.4); ``pipeline`` chains them the
way the batch job runs them.
"""

from postproc.binarise import road_mask
from postproc.blobs import remove_small_blobs, remove_small_instance_blobs
from postproc.config import PostprocConfig
from postproc.errors import PostprocConfigError, PostprocError, PostprocInputError
from postproc.horizon import clear_top, horizon_rows
from postproc.lines import LaneLine, sort_lines
from postproc.pipeline import LaneResult, clean_instances, clean_road, enet_regions, lanenet_lanes
from postproc.polygons import LanePolygon, fill_polygon, lane_polygons
from postproc.region import Region, outline_of, road_regions
from postproc.validate import as_road_mask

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
