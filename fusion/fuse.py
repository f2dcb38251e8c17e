"""Fusion of any set of algorithms over one frame's outputs."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from fusion.confidence import confidence_map
from fusion.config import DEFAULT_FUSION, FusionConfig
from fusion.errors import FusionInputError
from fusion.representation import RoadRepresentation
from fusion.stats import RegionStat
from postproc.errors import PostprocError
from postproc.region import Region


def collect_regions(
    algorithms: Sequence[RoadRepresentation], outputs: Mapping[str, Any]
) -> dict[str, list[Region]]:
    """Each algorithm's regions for this frame, by its name, in the order given."""
    collected: dict[str, list[Region]] = {}
    for algorithm in algorithms:
        if algorithm.name in collected:
            raise FusionInputError(f"two algorithms are both named {algorithm.name!r}; names must be unique.")
        try:
            collected[algorithm.name] = list(algorithm.regions(outputs))
        except KeyError as missing:
            message = f"algorithm {algorithm.name!r} needs output {missing} for this frame."
            raise FusionInputError(message) from None
        except PostprocError as error:
            raise FusionInputError(f"algorithm {algorithm.name!r}: {error}") from None
    return collected


def fuse(
    algorithms: Sequence[RoadRepresentation],
    outputs: Mapping[str, Any],
    config: FusionConfig = DEFAULT_FUSION,
) -> tuple[np.ndarray, list[RegionStat]]:
    """Run every algorithm on ``outputs`` and sum their regions into the confidence map."""
    return confidence_map(collect_regions(algorithms, outputs), config)
