"""The ego lane of a TuSimple label, as a polygon and a mask, and the IoU of two masks.

TuSimple labels lane lines, not lanes. The vehicle's own lane lies between the two label lines
nearest the image's bottom centre on either side, each line's position at the bottom row taken by
extending its lowest labelled points straight down (a line that leaves the image through its side
above the bottom row, an outer lane's line, then lies far outside, where it belongs, rather than
near the centre where its last labelled point is). The lane is the polygon between the two lines
over the ``h_samples`` rows both have a point in: what the label shows, nothing extrapolated.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

#: How many of a line's lowest labelled points give its direction at the bottom.
BOTTOM_POINTS = 4


def _bottom_x(xs: np.ndarray, ys: np.ndarray, bottom: float) -> float:
    """x at row ``bottom`` of the straight line through a line's lowest labelled points."""
    low = np.argsort(ys)[-BOTTOM_POINTS:]
    slope, intercept = np.polyfit(ys[low], xs[low], 1)
    return float(intercept + slope * bottom)


def ego_lane_polygon(
    lanes: Sequence[Sequence[float]], h_samples: Sequence[float], width: int, height: int
) -> np.ndarray | None:
    """The (K, 2) float32 (x, y) polygon of the label's ego lane in a ``width``×``height`` image (the
    label's own pixels): the left line down its shared rows, then the right one up; None when the
    label has no line on one side of the bottom centre or the two share fewer than two rows."""
    ys = np.asarray(h_samples, np.float64)
    centre, bottom = (width - 1) / 2, height - 1.0
    left: tuple[float, np.ndarray] | None = None
    right: tuple[float, np.ndarray] | None = None
    for lane in lanes:
        xs = np.asarray(lane, np.float64)
        if np.count_nonzero(xs >= 0) < 2:
            continue
        x = _bottom_x(xs[xs >= 0], ys[xs >= 0], bottom)
        if x < centre and (left is None or x > left[0]):
            left = (x, xs)
        elif x >= centre and (right is None or x < right[0]):
            right = (x, xs)
    if left is None or right is None:
        return None
    shared = (left[1] >= 0) & (right[1] >= 0)
    if np.count_nonzero(shared) < 2:
        return None
    rows = ys[shared]
    down = np.stack([left[1][shared], rows], axis=1)
    up = np.stack([right[1][shared], rows], axis=1)[::-1]
    return np.concatenate([down, up]).astype(np.float32)


def polygon_mask(
    polygon: np.ndarray, width: int, height: int, scale: tuple[float, float] = (1.0, 1.0)
) -> np.ndarray:
    """Boolean ``height``×``width`` mask of ``polygon`` ((K, 2) x, y), its points first scaled by
    ``scale`` (sx, sy) through pixel centres (the geometry of ``cv2.resize``)."""
    sx, sy = scale
    points = (np.asarray(polygon, np.float64) + 0.5) * np.array([sx, sy]) - 0.5
    mask = np.zeros((height, width), np.uint8)
    cv2.fillPoly(mask, [np.round(points).astype(np.int32)], 1)
    return mask.view(np.bool_)


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks of one shape (0 when both are empty)."""
    union = np.count_nonzero(a | b)
    return float(np.count_nonzero(a & b) / union) if union else 0.0
