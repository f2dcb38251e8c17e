"""Outer lanes that ENet sees none of as road, kept out of the robust method's lanes with the lines
beyond them (issue 24).

LaneNet also finds lines that are not on the road: the edge of a pavement beyond the kerb, the foot
of a wall. The lane it then builds between the kerb and that line is a lane of pavement. ENet knows
where the road is: an outer lane (the first or the last, and then the next one in) of which ENet
calls less than ``min_share`` of the pixels road is dropped, with the line that bounds it on the
outside and any line further out. Only while ENet sees the road in the frame (one of its lanes at
least half road): where ENet fails (a wet road, a dazzled camera) it cannot judge, and LaneNet's
lanes stay as they are, so one network still carries the map when the other fails.

On the real frames in ``../shared`` every lane the labels hold is well above the threshold, and the
Aveiro street's lane of pavement far below it (benchmarks/RESULTS.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from postproc.config import SEES_THE_ROAD
from postproc.polygons import LanePolygon


def lane_road_shares(polygons: Sequence[LanePolygon], road: np.ndarray) -> list[float]:
    """The share of each lane's pixels that ENet's ``road`` (bool, any resolution) calls road."""
    if not polygons:
        return []
    height, width = polygons[0].mask.shape
    if road.shape != (height, width):
        road = cv2.resize(road.astype(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST) > 0
    return [float(np.count_nonzero(p.mask & road)) / max(np.count_nonzero(p.mask), 1) for p in polygons]


def on_road_span(polygons: Sequence[LanePolygon], road: np.ndarray, min_share: float) -> tuple[int, int]:
    """The lanes to keep, ``polygons[first:stop]`` (all of them when none is off the road)."""
    shares = lane_road_shares(polygons, road)
    first, stop = 0, len(polygons)
    if min_share <= 0 or not shares or max(shares) < SEES_THE_ROAD:
        return first, stop
    while shares[first] < min_share:
        first += 1
    while shares[stop - 1] < min_share:
        stop -= 1
    return first, stop


def keep_on_road(
    n_lines: int, polygons: Sequence[LanePolygon], road: np.ndarray, min_share: float
) -> tuple[list[int], list[LanePolygon]]:
    """Of ``n_lines`` lines and their lanes, the indices of the lines kept and the lanes kept (their
    ``left`` renumbered among those lines). The outer lanes off the road are dropped and, on a side
    where one was, so is every line beyond the outermost lane left."""
    first, stop = on_road_span(polygons, road, min_share)
    if (first, stop) == (0, len(polygons)):
        return list(range(n_lines)), list(polygons)
    low = polygons[first].left if first > 0 else 0
    high = polygons[stop - 1].right if stop < len(polygons) else n_lines - 1
    kept = [LanePolygon(left=p.left - low, vertices=p.vertices, mask=p.mask) for p in polygons[first:stop]]
    return list(range(low, high + 1)), kept
