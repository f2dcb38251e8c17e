"""A frame with its pre-labels drawn over it, to see what a person will correct before uploading the
export (``--previews``): the road filled in its label's colour, its boundaries and the lanes' outlined."""

from __future__ import annotations

import cv2
import numpy as np

from labelling.categories import LANE, ROAD
from labelling.prelabels import PreLabels

#: How strongly the road's colour covers the frame.
ROAD_ALPHA = 0.4


def _bgr(color: str) -> tuple[int, int, int]:
    value = int(color.lstrip("#"), 16)
    return (value & 0xFF, (value >> 8) & 0xFF, value >> 16)


def draw_prelabels(image: np.ndarray, labels: PreLabels) -> np.ndarray:
    """``image`` (BGR, the frame's size) with ``labels`` drawn over it."""
    out = image.copy()
    road = np.zeros(out.shape[:2], bool)
    for shape in labels.road:
        road |= shape.mask
    tint = np.array(_bgr(ROAD.color), np.float64)
    out[road] = ((1 - ROAD_ALPHA) * out[road] + ROAD_ALPHA * tint).astype(np.uint8)
    thickness = max(1, round(out.shape[1] / 640))
    for shape in labels.road:
        for loop in (shape.outer, *shape.holes):
            cv2.polylines(
                out, [np.round(loop).astype(np.int32)], True, _bgr(ROAD.color), thickness, cv2.LINE_AA
            )
    for lane in labels.lanes:
        points = np.round(lane - 0.5).astype(np.int32)
        cv2.polylines(out, [points], True, _bgr(LANE.color), 2 * thickness, cv2.LINE_AA)
    return out


__all__ = ["draw_prelabels"]
