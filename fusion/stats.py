"""Per-frame statistics of the fusion, shaped for a Parquet row."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class RegionStat:
    """One region as it entered the map: algorithm, area (pixels of the map), solidity and weight."""

    source: str
    area: int
    solidity: float
    weight: float


@dataclass(frozen=True, slots=True)
class FrameStats:
    """What fusion found in one frame.

    ``regions`` lists ENet's regions first (largest first), then the lanes left to right, then any
    further algorithm's. ``n_representations`` is the N the weights were divided by. ``has_map`` says
    whether any pixel got confidence > 0 and ``confidence_nonzero`` is the fraction that did;
    ``over_lane_limit`` flags more lanes than the drive can have; ``ego_lane`` is the index among
    LaneNet's lanes of the vehicle's own (None: none found).
    """

    enet_regions: int
    lanenet_lines: int
    lanenet_lanes: int
    n_representations: int
    regions: tuple[RegionStat, ...]
    confidence_mean: float
    confidence_max: float
    confidence_nonzero: float
    has_map: bool
    over_lane_limit: bool
    ego_lane: int | None = None

    def as_row(self) -> dict[str, object]:
        """Flat columns for one Parquet row, named as in ``frames.parquet``; per-region values are lists.

        ``n_representations`` and ``confidence_max`` are not columns there and stay attributes only.
        """
        return {
            "enet_regions": self.enet_regions,
            "lanenet_lines": self.lanenet_lines,
            "lanenet_lanes": self.lanenet_lanes,
            "region_source": [r.source for r in self.regions],
            "region_area": [r.area for r in self.regions],
            "region_solidity": [r.solidity for r in self.regions],
            "region_weight": [r.weight for r in self.regions],
            "confidence_mean": self.confidence_mean,
            "confidence_nonzero": self.confidence_nonzero,
            "has_map": self.has_map,
            "over_lane_limit": self.over_lane_limit,
            "ego_lane": self.ego_lane,
        }
