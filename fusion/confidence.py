"""The confidence map: C = sum over regions of w_i * P_i (paper, section 3.5).

Each region's mask is brought to the map's resolution (nearest neighbour), its solidity s_i measured
there, and it weighs w_i = s_i / N, N the number of algorithms taking part ("solidity", the paper),
or 1 / N ("uniform", the older method), or what a plug-in rule says (``fusion.rules``). Each
algorithm's regions are laid down with a per-pixel maximum before the algorithms are summed. For
disjoint regions (ENet's connected components, lanes that only touch) this is exactly the paper's
sum; where one algorithm's own regions overlap (the shared edge of two adjacent lanes, crossing
lines) it keeps that algorithm from voting twice for the same pixel. As every w_i <= 1/N and at most
N algorithms add, the map stays in [0, 1].

A map rule (``learned``: ``fusion.learned_rule``) makes C from every algorithm's regions at once
instead; each region's weight is then the paper's s_i / N, kept for reference.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import cv2
import numpy as np

from fusion.config import DEFAULT_FUSION, FusionConfig
from fusion.contract import checked_weight, third_party
from fusion.errors import FusionConfigError, FusionInputError
from fusion.learned_rule import LEARNED, learned_map, read_rule
from fusion.rules import BUILT_IN_RULES, MAP_RULES, get_rule
from fusion.solidity import solidity
from fusion.stats import RegionStat
from postproc.region import Region


def to_output(mask: np.ndarray, output_size: tuple[int, int]) -> np.ndarray:
    """``mask`` (bool H×W) resized to ``output_size`` (width, height) with nearest-neighbour."""
    width, height = output_size
    if mask.shape == (height, width):
        return mask
    resized = cv2.resize(mask.view(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST_EXACT)
    return resized.view(np.bool_)


def scale_points(
    points: np.ndarray, source_shape: tuple[int, ...], output_size: tuple[int, int]
) -> np.ndarray:
    """(K, 2) (x, y) pixel coordinates of an H×W source mapped to the map's pixels (centres aligned)."""
    height, width = source_shape[:2]
    scale = np.array([output_size[0] / width, output_size[1] / height], np.float32)
    return ((np.asarray(points, np.float32) + 0.5) * scale - 0.5).astype(np.float32)


def region_weight(
    solidity: float, n_representations: int, rule: str = "solidity", mask: np.ndarray | None = None
) -> float:
    """The region's weight by the rule named ``rule`` (``fusion.rules``: s_i / N, the paper's, or 1 / N,
    the older method's, or a plug-in's from the region's ``mask`` and solidity), held to [0, 1 / N];
    0 when N = 0."""
    if n_representations <= 0:
        return 0.0
    rule = "solidity" if rule in MAP_RULES else rule  # a map rule's regions: the paper's, for reference
    chosen = get_rule(rule)
    mask = mask if mask is not None else np.zeros((0, 0), np.bool_)
    if rule in BUILT_IN_RULES:
        weight = chosen.weight(mask, solidity, n_representations)
    else:  # a plug-in's: it sees a read-only mask, and whatever it does is this frame's error
        view = mask.view()
        view.flags.writeable = False
        with third_party(f"the fusion rule {rule!r}"):
            weight = chosen.weight(view, solidity, n_representations)
    return min(max(checked_weight(weight, rule), 0.0), 1.0 / n_representations)


def _region_mask(region: object, name: str) -> np.ndarray:
    mask = getattr(region, "mask", None)
    if not isinstance(mask, np.ndarray) or mask.ndim != 2 or mask.dtype != np.bool_ or mask.size == 0:
        raise FusionInputError(f"algorithm {name!r} returned a region without a non-empty 2-D boolean mask.")
    return mask


def measured_regions(
    representations: Mapping[str, Sequence[Region]], config: FusionConfig = DEFAULT_FUSION
) -> dict[str, list[tuple[np.ndarray, float]]]:
    """Each algorithm's regions as the map measures them: (mask at the map's resolution, its solidity)."""
    out: dict[str, list[tuple[np.ndarray, float]]] = {}
    for name, regions in representations.items():
        masks = [to_output(_region_mask(region, name), config.output_size) for region in regions]
        out[name] = [(mask, solidity(mask)) for mask in masks]
    return out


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
    total, stats, _ = confidence_layers(representations, config)
    return total, stats


def confidence_layers(
    representations: Mapping[str, Sequence[Region]], config: FusionConfig = DEFAULT_FUSION
) -> tuple[np.ndarray, list[RegionStat], dict[str, np.ndarray]]:
    """``confidence_map``, and each algorithm's road at the map's resolution (the union of its regions,
    bool): what the algorithms' agreement is measured on (``fusion.agreement``)."""
    width, height = config.output_size
    n = count_representations(representations, config.count_empty)
    total = np.zeros((height, width), np.float32)
    stats: list[RegionStat] = []
    roads: dict[str, np.ndarray] = {}
    measured = measured_regions(representations, config)
    for name, regions in measured.items():
        layer = np.zeros((height, width), np.float32)
        road = np.zeros((height, width), np.bool_)
        for mask, shape_score in regions:
            weight = region_weight(shape_score, n, config.rule, mask)
            np.maximum(layer, mask * np.float32(weight), out=layer)
            road |= mask
            stats.append(RegionStat(name, int(np.count_nonzero(mask)), shape_score, weight))
        total += layer
        roads[name] = road
    if config.rule == LEARNED:
        total = _learned(config, measured, (height, width))
    np.clip(total, 0.0, 1.0, out=total)
    return total, stats, roads


def _learned(
    config: FusionConfig, measured: Mapping[str, list[tuple[np.ndarray, float]]], shape: tuple[int, int]
) -> np.ndarray:
    """The learned rule's map; the frame's error when its algorithms are not the rule's."""
    if config.model is None:
        raise FusionConfigError("the learned fusion rule needs its rule file (--fusion-model RULE.json).")
    rule = read_rule(config.model)
    if set(measured) != set(rule.algorithm_names):
        raise FusionInputError(
            f"the learned rule weighs {', '.join(rule.algorithm_names)}; "
            f"this frame has {', '.join(measured)}."
        )
    return learned_map(rule, measured, shape)
