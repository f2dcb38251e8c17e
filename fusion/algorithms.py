"""The algorithms that take part in the fusion: what one must offer, and the paper's two.

A road algorithm is a small object with a ``name``, the frame inputs it ``needs`` (``"image"``, the
BGR frame, or a network's output such as ``"enet_road"`` and ``"lanenet_instances"``), and
``detect(inputs)`` returning what it found in one frame as a ``Detection``: its road regions (each a
mask at the algorithm's own working resolution, with an outline for drawing) and any lines it drew
them from. ``fuse_frame`` runs a list of them; ``fusion.registry`` names them, so a third network or
a classical detector takes part by implementing this and registering, with no change after fusion.
Optional class attributes say how an algorithm is drawn and what it reads (``fusion.registry.describe``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from postproc.config import DEFAULT_POSTPROC, PostprocConfig
from postproc.lane_fit import LineFit
from postproc.pipeline import enet_regions, lanenet_lanes
from postproc.region import Region
from postproc.robust_lanes import fit_strip

ENET = "enet"
LANENET = "lanenet"


@dataclass(frozen=True, slots=True, eq=False)
class Detection:
    """What one algorithm found in one frame.

    ``regions``: its road regions in the order it ranks them; ``shape``: (H, W) of the resolution it
    worked at (of every region mask, outline and line); ``lines``: point strips (K, 2) of (x, y) it
    drew the regions from (LaneNet's lane lines, left to right), for drawing; ``line_fits``: those
    lines as curves x(y), where it fits them; ``ego``: the index of the region the vehicle is in, when
    it knows; ``over_limit``: it found more than is plausible (LaneNet: more lanes than the road can
    have).
    """

    regions: list[Region]
    shape: tuple[int, int]
    lines: list[np.ndarray] = field(default_factory=list)
    line_fits: list[LineFit] = field(default_factory=list)
    ego: int | None = None
    over_limit: bool = False


@runtime_checkable
class RoadAlgorithm(Protocol):
    """An algorithm that returns road regions for a frame (see the module docstring)."""

    @property
    def name(self) -> str: ...

    @property
    def needs(self) -> tuple[str, ...]: ...

    def detect(self, inputs: Mapping[str, Any]) -> Detection:
        """What it finds in one frame's ``inputs`` (keys: at least ``needs``); no regions for none."""
        ...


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
    network: ClassVar[str] = "enet"
    #: The count columns ``frames.parquet`` had for it before the registry ("regions": column).
    legacy_columns: ClassVar[dict[str, str]] = {"regions": "enet_regions"}

    def detect(self, inputs: Mapping[str, Any]) -> Detection:
        road = inputs["enet_road"]
        return Detection(enet_regions(road, self.config, source=self.name), road.shape[:2])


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
    network: ClassVar[str] = "lanenet"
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
            over_limit=len(regions) > self.config.max_lanes,
        )


#: The paper's post-processing: its lane method, the rest at the defaults (which are the paper's).
PAPER_POSTPROC = PostprocConfig(lane_method="paper")


def paper_algorithms(config: PostprocConfig = PAPER_POSTPROC) -> list[RoadAlgorithm]:
    """The paper's two, ENet's road and LaneNet's lanes, by the paper's lane method unless ``config``
    says another (a job's default list is ``fusion.registry.DEFAULT_ALGORITHMS`` with its settings)."""
    return [EnetRoad(config), LanenetLanes(config)]
