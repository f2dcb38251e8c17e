"""Lane-line ground truth: instance masks in LaneNet's convention and TuSimple polylines, from one geometry.

A lane line is the centre of its paint, followed through the gaps of dashed lines (as TuSimple and
LaneNet label them), drawn with a thickness that scales with the image height, up to
``truth_range_m`` ahead. Whatever stands in front of it (vehicles, trees, buildings on a bend) removes
it. Lines are numbered left to right among those visible: instance ``k + 1`` is ``lanes[k]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from synthetic.camera import View
from synthetic.canvas import LIMIT, SHIFT, fixed_point
from synthetic.config import TUSIMPLE_H_SAMPLES_720, SyntheticConfig
from synthetic.road import at_offset, line_samples
from synthetic.scene import Road

ABSENT = -2
"""TuSimple's x for a row where the lane is not there."""
NEAREST_M = 1.0


def h_samples_for(height: int) -> np.ndarray:
    """TuSimple's label rows (160, 170, ... 710 of 720) scaled to an image ``height``."""
    rows = np.round(np.asarray(TUSIMPLE_H_SAMPLES_720, np.float64) * height / 720.0).astype(np.int32)
    return np.unique(np.clip(rows, 0, height - 1))


def line_thickness(height: int, config: SyntheticConfig) -> int:
    """Lane-line truth thickness in pixels at an image height."""
    return max(1, round(config.truth_line_px_720 * height / 720.0))


@dataclass(frozen=True)
class LaneTruth:
    """Lane-line truth of one frame."""

    instances: np.ndarray
    """uint8 HxW: 0 none, ``k + 1`` for the ``k``-th visible line from the left."""
    lanes: np.ndarray
    """int32 ``(lines, len(h_samples))``: x of each visible line at each row, ``ABSENT`` where not there."""
    h_samples: np.ndarray
    offsets_m: tuple[float, ...]
    """Lateral offset from the centreline of each visible line, left to right."""


def line_pixels(view: View, road: Road, offset_m: float, far_m: float) -> np.ndarray:
    """Pixels ``(N, 2)`` of a lane line from ``NEAREST_M`` to ``far_m`` ahead (before the camera)."""
    y = line_samples(max(NEAREST_M, view.near_m), far_m)
    ground = at_offset(road, y, offset_m).astype(np.float64)
    points = np.concatenate([ground, np.zeros((len(y), 1))], axis=1)
    uv, z = view.project(points)
    keep = z > view.near_m
    keep[keep] = np.all(np.abs(uv[keep]) < LIMIT, axis=1)
    return uv[keep]


def sample_rows(uv: np.ndarray, rows: np.ndarray, width: int, blocked: np.ndarray) -> np.ndarray:
    """x of a projected line at each row (``ABSENT`` above/below it, outside the image, or where blocked)."""
    out = np.full(len(rows), ABSENT, np.int32)
    if len(uv) < 2:
        return out
    order = np.argsort(uv[:, 1])
    v, u = uv[order, 1], uv[order, 0]
    inside = (rows >= v[0]) & (rows <= v[-1])
    x = np.interp(rows.astype(np.float64), v, u)
    xi = np.round(x).astype(np.int64)
    inside &= (xi >= 0) & (xi < width)
    idx = np.nonzero(inside)[0]
    keep = idx[~blocked[rows[idx], xi[idx]]]
    out[keep] = xi[keep]
    return out


def lane_truth(
    view: View, road: Road, occluded: np.ndarray, config: SyntheticConfig, rows: np.ndarray | None = None
) -> LaneTruth:
    """The lane-line instance map and TuSimple polylines of a frame whose occluders are ``occluded``."""
    width, height = view.size
    rows = h_samples_for(height) if rows is None else np.asarray(rows, np.int32)
    blocked = occluded.astype(bool)
    thickness = line_thickness(height, config)
    instances = np.zeros((height, width), np.uint8)
    lanes, offsets = [], []
    for k in range(road.lanes + 1):
        offset = road.line_offset_m(k)
        uv = line_pixels(view, road, offset, config.truth_range_m)
        xs = sample_rows(uv, rows, width, blocked)
        if np.count_nonzero(xs != ABSENT) < config.min_visible_samples:
            continue
        label = len(lanes) + 1
        cv2.polylines(instances, [fixed_point(uv)], False, label, thickness, cv2.LINE_8, SHIFT)
        lanes.append(xs)
        offsets.append(offset)
    instances[blocked] = 0
    table = np.array(lanes, np.int32).reshape(len(lanes), len(rows))
    return LaneTruth(instances, table, rows, tuple(offsets))
