"""The paper's two algorithms, each registered where it is defined: ENet's road and LaneNet's lanes.

Each is a ``fusion.detection.RoadAlgorithm`` named after its network (``inference.meta``); optional
class attributes say how it is drawn and what it reads (``fusion.registry.describe``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from fusion.detection import Detection, RoadAlgorithm
from fusion.registry import register
from inference.meta import ENET, LANENET
from postproc.config import DEFAULT_POSTPROC, PostprocConfig
from postproc.pipeline import enet_regions, lanenet_lanes
from postproc.robust_lanes import fit_strip


@register(ENET)
@dataclass(frozen=True, slots=True)
class EnetRoad:
    """ENet's road representation: the connected regions of its cleaned road mask, largest first."""

    config: PostprocConfig = DEFAULT_POSTPROC
    name: str = ENET
    needs: tuple[str, ...] = ("enet_road",)
    label: ClassVar[str] = "ENet"
    color: ClassVar[tuple[float, float, float, float]] = (0.15, 0.9, 0.3, 1.0)
    plot_color: ClassVar[str] = "#2a9d3f"
    lanes: ClassVar[bool] = False
    #: The network whose checkpoint its results come from (run.json names it with the algorithm).
    network: ClassVar[str] = ENET
    #: The count columns ``frames.parquet`` had for it before the registry ("regions": column).
    legacy_columns: ClassVar[dict[str, str]] = {"regions": "enet_regions"}

    def detect(self, inputs: Mapping[str, Any]) -> Detection:
        road = inputs["enet_road"]
        return Detection(enet_regions(road, self.config, source=self.name), road.shape[:2])


@register(LANENET)
@dataclass(frozen=True, slots=True)
class LanenetLanes:
    """LaneNet's road representation: the lane polygons between its sorted lines, left to right (the
    lines drawn as their pixels' row means by the paper's method, as their fitted curves by the
    robust one, which also keeps outer lanes that the frame's ``enet_road``, where it has one, sees
    none of as road out: ``postproc.off_road_lanes``)."""

    config: PostprocConfig = DEFAULT_POSTPROC
    name: str = LANENET
    needs: tuple[str, ...] = ("lanenet_instances",)
    label: ClassVar[str] = "LaneNet"
    color: ClassVar[tuple[float, float, float, float]] = (1.0, 0.25, 0.25, 1.0)
    plot_color: ClassVar[str] = "#d1495b"
    lanes: ClassVar[bool] = True
    palette: ClassVar[bool] = True
    network: ClassVar[str] = LANENET
    legacy_columns: ClassVar[dict[str, str]] = {"lines": "lanenet_lines", "regions": "lanenet_lanes"}

    def detect(self, inputs: Mapping[str, Any]) -> Detection:
        road = inputs.get("enet_road")  # the robust method keeps lanes ENet sees none of out
        lanes = lanenet_lanes(inputs["lanenet_instances"], self.config, road)
        regions = lanes.regions(self.name)
        if self.config.lane_method == "paper":
            strips = [line.row_strip() for line in lanes.lines]
        else:
            strips = [fit_strip(fit) for fit in lanes.fits]
        return Detection(
            regions,
            lanes.instances.shape[:2],
            strips,
            line_fits=lanes.fits,
            ego=lanes.ego,
            over_limit=self.config.max_lanes is not None and len(regions) > self.config.max_lanes,
        )


#: The paper's post-processing: its lane method and its roads' lane limit, the rest at the defaults
#: (which are the paper's).
PAPER_POSTPROC = PostprocConfig(lane_method="paper", max_lanes=3)


def paper_algorithms(config: PostprocConfig = PAPER_POSTPROC) -> list[RoadAlgorithm]:
    """The paper's two, ENet's road and LaneNet's lanes, by the paper's lane method unless ``config``
    says another (a job's default list is ``fusion.registry.DEFAULT_ALGORITHMS`` with its settings)."""
    return [EnetRoad(config), LanenetLanes(config)]
