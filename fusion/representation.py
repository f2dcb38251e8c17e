"""What an algorithm must offer to take part in the fusion, and the two the paper uses.

A road representation is anything with a ``name`` and a ``regions(outputs)`` method returning the
regions it finds in one frame's outputs; a third network or a classical lane detector plugs in by
implementing this, with no change to fusion.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from postproc.config import DEFAULT_POSTPROC, PostprocConfig
from postproc.pipeline import enet_regions, lanenet_lanes
from postproc.region import Region


@runtime_checkable
class RoadRepresentation(Protocol):
    """An algorithm that returns road regions for a frame."""

    @property
    def name(self) -> str: ...

    def regions(self, outputs: Mapping[str, Any]) -> list[Region]:
        """The regions found in ``outputs`` (one frame's network outputs by name); [] for none."""
        ...


@dataclass(frozen=True, slots=True)
class EnetRoad:
    """ENet's road representation: connected regions of the cleaned road mask in ``outputs[key]``."""

    config: PostprocConfig = DEFAULT_POSTPROC
    key: str = "enet_road"
    name: str = "enet"

    def regions(self, outputs: Mapping[str, Any]) -> list[Region]:
        return enet_regions(outputs[self.key], self.config, source=self.name)


@dataclass(frozen=True, slots=True)
class LanenetLanes:
    """LaneNet's road representation: the lane polygons between its sorted lines in ``outputs[key]``."""

    config: PostprocConfig = DEFAULT_POSTPROC
    key: str = "lanenet_instances"
    name: str = "lanenet"

    def regions(self, outputs: Mapping[str, Any]) -> list[Region]:
        return lanenet_lanes(outputs[self.key], self.config).regions(self.name)
