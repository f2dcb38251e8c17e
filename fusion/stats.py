"""Per-frame statistics of the fusion, shaped for a Parquet row."""

from __future__ import annotations

from dataclasses import dataclass, field

from fusion.registry import legacy_columns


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

    ``algorithms``: the algorithms that took part, in order; ``regions`` lists each one's regions in
    that order (ENet's largest first, lanes left to right), with ``regions_by_algorithm`` and
    ``lines_by_algorithm`` their counts. ``n_representations`` is the N the weights were divided by.
    ``has_map`` says whether any pixel got confidence > 0 and ``confidence_nonzero`` is the fraction
    that did. ``lane_source`` is the first algorithm whose regions are lanes (``describe(a).lanes``):
    ``ego_lane`` (the index among its lanes of the vehicle's own; None: none found) and
    ``over_lane_limit`` (more lanes than the road can have) are its. ``agreement_iou`` holds each pair
    of algorithms' IoU, ``agreement_min`` the lowest (None with fewer than two algorithms) and
    ``disagreement_mean`` the mean of the per-pixel disagreement (``fusion.agreement``).
    """

    algorithms: tuple[str, ...]
    regions_by_algorithm: dict[str, int]
    lines_by_algorithm: dict[str, int]
    n_representations: int
    regions: tuple[RegionStat, ...]
    confidence_mean: float
    confidence_max: float
    confidence_nonzero: float
    has_map: bool
    over_lane_limit: bool
    ego_lane: int | None = None
    lane_source: str | None = None
    agreement_iou: dict[str, float] = field(default_factory=dict)
    agreement_min: float | None = None
    disagreement_mean: float = 0.0

    def __getattr__(self, name: str) -> int:
        """A count column that predates the registry (``enet_regions`` …), as an attribute."""
        if name in legacy_columns():
            return self.legacy_counts()[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def legacy_counts(self) -> dict[str, int]:
        """The count columns that predate the registry (``fusion.registry.legacy_columns()``): 0 for an
        algorithm that did not take part."""
        counts = {"regions": self.regions_by_algorithm, "lines": self.lines_by_algorithm}
        return {column: counts[what].get(name, 0) for column, (name, what) in legacy_columns().items()}

    def as_row(self) -> dict[str, object]:
        """Flat columns for one Parquet row, named as in ``frames.parquet``; per-region values are lists.

        ``n_representations`` and ``confidence_max`` are not columns there and stay attributes only.
        """
        return {
            **self.legacy_counts(),
            "region_source": [r.source for r in self.regions],
            "region_area": [r.area for r in self.regions],
            "region_solidity": [r.solidity for r in self.regions],
            "region_weight": [r.weight for r in self.regions],
            "confidence_mean": self.confidence_mean,
            "confidence_nonzero": self.confidence_nonzero,
            "has_map": self.has_map,
            "over_lane_limit": self.over_lane_limit,
            "ego_lane": self.ego_lane,
            "algorithm_regions": dict(self.regions_by_algorithm),
            "agreement_iou": dict(self.agreement_iou),
            "agreement_min": self.agreement_min,
            "disagreement_mean": self.disagreement_mean,
        }
