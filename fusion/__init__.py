"""Fusion of road representations into a per-pixel road confidence map (solidity-weighted).

Each algorithm (``fusion.algorithms``: the paper's ENet road and LaneNet lanes, or any object with a
name, the inputs it needs and ``detect``) returns regions; each region weighs w_i = s_i / N (its
solidity over the number of algorithms taking part), or 1 / N under the older "uniform" rule; the
map is the sum of the weighted region masks at one output resolution (paper, section 3.5).
``fuse_frame(inputs, algorithms)`` is the per-frame call.
"""

from fusion.algorithms import EnetRoad, LanenetLanes, paper_algorithms
from fusion.classical_lanes import ClassicalEgoLane  # registered where it is defined, as the two above
from fusion.confidence import (
    confidence_map,
    count_representations,
    region_weight,
    scale_points,
    to_output,
)
from fusion.config import DEFAULT_FUSION, RULES, FusionConfig
from fusion.detection import Detection, RoadAlgorithm
from fusion.errors import FusionConfigError, FusionError, FusionInputError
from fusion.frame import FusedFrame, fuse_frame
from fusion.solidity import convex_hull_area, solidity
from fusion.stats import FrameStats, RegionStat
from inference.meta import ENET, LANENET
from postproc.region import Region

__all__ = [
    "DEFAULT_FUSION",
    "ENET",
    "LANENET",
    "RULES",
    "ClassicalEgoLane",
    "Detection",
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
    "RoadAlgorithm",
    "confidence_map",
    "convex_hull_area",
    "count_representations",
    "fuse_frame",
    "paper_algorithms",
    "region_weight",
    "scale_points",
    "solidity",
    "to_output",
]
