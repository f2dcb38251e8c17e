"""The confidence map: C = sum over regions of w_i * P_i (paper, section 3.5).

Each algorithm's regions are laid down with a per-pixel maximum before the algorithms are summed. For
disjoint regions (ENet's connected components, lanes that only touch) this is exactly the paper's sum;
where one algorithm's own regions overlap (the shared edge of two adjacent lanes, crossing lines) it
keeps that algorithm from voting twice for the same pixel. As every w_i <= 1/N and at most N algorithms
add, the map stays in [0, 1].
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from fusion.config import DEFAULT_FUSION, FusionConfig
from fusion.errors import FusionInputError
from fusion.resize import to_output
from fusion.solidity import solidity
from fusion.stats import RegionStat
from fusion.weights import region_weight
from postproc.region import Region


def _region_mask(region: object, name: str) -> np.ndarray:
    mask = getattr(region, "mask", None)
    if not isinstance(mask, np.ndarray) or mask.ndim != 2 or mask.dtype != np.bool_ or mask.size == 0:
        raise FusionInputError(f"algorithm {name!r} returned a region without a non-empty 2-D boolean mask.")
    return mask


def count_representations(representations: Mapping[str, Sequence[Region]], count_empty: bool) -> int:
    """N: the algorithms taking part, or only those that returned a region when ``count_empty`` is False."""
    if count_empty:
        return len(representations)
    return sum(1 for regions in representations.values() if regions)


def confidence_map(
    representations: Mapping[str, Sequence[Region]], config: FusionConfig = DEFAULT_FUSION
) -> tuple[np.ndarray, list[RegionStat]]:
    """The float32 map (H×W of ``config.output_size``, in [0, 1]) and each region's statistics.

    ``representations`` maps each algorithm's name to the regions it returned for this frame (an
    empty list when it ran and found nothing); stats follow the mapping's order, then each list's.
    """
    width, height = config.output_size
    n = count_representations(representations, config.count_empty)
    total = np.zeros((height, width), np.float32)
    stats: list[RegionStat] = []
    for name, regions in representations.items():
        layer = np.zeros((height, width), np.float32)
        for region in regions:
            mask = to_output(_region_mask(region, name), config.output_size)
            shape_score = solidity(mask)
            weight = region_weight(shape_score, n, config.rule)
            np.maximum(layer, mask * np.float32(weight), out=layer)
            stats.append(RegionStat(name, int(np.count_nonzero(mask)), shape_score, weight))
        total += layer
    np.clip(total, 0.0, 1.0, out=total)
    return total, stats
