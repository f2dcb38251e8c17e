"""Where the algorithms disagree: a review signal, per frame and per pixel.

Each algorithm's road is the union of its regions at the map's resolution. Per frame, every pair's
agreement is the IoU of their roads (1 when both found no road: they agree there is none); the lowest
pair is the frame's ``agreement_min``, what the report ranks frames by. Per pixel, the disagreement is
the spread of the algorithms' votes, 4·p·(1 − p) with p the share saying "road": 0 where they all
agree, 1 where they split evenly (two algorithms: exactly one says road).
"""

from __future__ import annotations

from collections.abc import Mapping
from itertools import combinations

import numpy as np

#: Between the two names of a pair, in the keys of ``pairwise_iou`` (``agreement_iou`` in the Parquet).
PAIR_SEPARATOR = "|"


def pair_key(first: str, second: str) -> str:
    return f"{first}{PAIR_SEPARATOR}{second}"


def pairwise_iou(roads: Mapping[str, np.ndarray]) -> dict[str, float]:
    """IoU of each pair of roads (bool masks of one shape), in the mapping's order: ``"a|b": iou``."""
    out = {}
    for (a, road_a), (b, road_b) in combinations(roads.items(), 2):
        union = np.count_nonzero(road_a | road_b)
        out[pair_key(a, b)] = 1.0 if union == 0 else float(np.count_nonzero(road_a & road_b) / union)
    return out


def disagreement_map(roads: Mapping[str, np.ndarray], shape: tuple[int, int]) -> np.ndarray:
    """float32 H×W in [0, 1]: the spread of the algorithms' votes per pixel (zeros for fewer than two)."""
    if len(roads) < 2:
        return np.zeros(shape, np.float32)
    votes = np.zeros(shape, np.float32)
    for road in roads.values():
        votes += road
    p = votes / np.float32(len(roads))
    return (np.float32(4.0) * p * (np.float32(1.0) - p)).astype(np.float32)
