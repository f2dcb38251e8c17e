"""Fusion of road representations into a per-pixel road confidence map (solidity-weighted).

Each algorithm returns regions; each region weighs w_i = s_i / N (its solidity over the number of
algorithms taking part), or 1 / N under the older "uniform" rule; the map is the sum of the weighted
region masks at one output resolution (paper, section 3.5). ``fuse_frame`` is the per-frame call.
"""

from fusion.confidence import confidence_map, count_representations
from fusion.config import DEFAULT_FUSION, RULES, FusionConfig
from fusion.errors import FusionConfigError, FusionError, FusionInputError
from fusion.frame import FusedFrame, fuse_frame
from fusion.fuse import collect_regions, fuse
from fusion.representation import EnetRoad, LanenetLanes, RoadRepresentation
from fusion.resize import scale_points, to_output
from fusion.solidity import convex_hull_area, solidity
from fusion.stats import FrameStats, RegionStat
from fusion.weights import region_weight
from postproc.region import Region

__all__ = [
    "DEFAULT_FUSION",
    "RULES",
    "EnetRoad",
    "FrameStats",
    "FusedFrame",
    "FusionConfig",
    "FusionConfigError",
    "FusionError",
    "FusionInputError",
    "LanenetLanes",
    "Region",
    "RegionStat",
    "RoadRepresentation",
    "collect_regions",
    "confidence_map",
    "convex_hull_area",
    "count_representations",
    "fuse",
    "fuse_frame",
    "region_weight",
    "scale_points",
    "solidity",
    "to_output",
]
