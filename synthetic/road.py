"""Road geometry in the car frame: the centreline, lateral offsets, and points along lane lines.

Everything that draws the road (image, masks, lane truth, objects on it) goes through these functions,
so the picture and its ground truth come from one geometry.
"""

from __future__ import annotations

import math

import numpy as np

from synthetic.scene import Road


def centreline(road: Road, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lateral position ``X`` of the centreline and its slope ``dX/dY`` at forward distances ``y``.

    The cubic holds up to ``fit_range_m``; beyond, the road goes straight on along its last direction.
    """
    c0, c1, c2, c3 = (np.float32(c) for c in road.centre)
    far = np.float32(road.fit_range_m)
    yc = np.minimum(y, far)
    slope = c1 + yc * (2 * c2 + yc * (3 * c3))
    x = c0 + yc * (c1 + yc * (c2 + yc * c3)) + slope * (y - yc)
    return x, slope


def lateral(road: Road, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Signed distance of ground points from the centreline, across the road (right positive)."""
    cx, slope = centreline(road, y)
    return (x - cx) / np.sqrt(np.float32(1.0) + slope * slope)


def at_offset(road: Road, s: np.ndarray, offset: float | np.ndarray) -> np.ndarray:
    """Car-frame ground points ``(N, 2)`` at ``s`` ahead, ``offset`` right of the centreline.

    Inverse of ``lateral`` along a row of constant ``Y = s``.
    """
    s = np.asarray(s, dtype=np.float32)
    cx, slope = centreline(road, s)
    x = cx + np.asarray(offset, dtype=np.float32) * np.sqrt(np.float32(1.0) + slope * slope)
    return np.stack([x, s], axis=-1)


def centre_point(road: Road, s: float) -> tuple[float, float]:
    """``centreline`` at one distance, in plain floats (objects are placed one by one)."""
    c0, c1, c2, c3 = road.centre
    yc = min(s, road.fit_range_m)
    slope = c1 + yc * (2 * c2 + yc * 3 * c3)
    return c0 + yc * (c1 + yc * (c2 + yc * c3)) + slope * (s - yc), slope


def point_at(road: Road, s: float, offset: float) -> tuple[float, float]:
    """``at_offset`` for one point: car-frame ``(X, Y)`` of ``offset`` right of the centreline at ``s``."""
    x, slope = centre_point(road, s)
    return x + offset * math.sqrt(1.0 + slope * slope), s


def heading(road: Road, s: float) -> float:
    """Direction of the road at ``s`` ahead, as an angle from the car's forward axis (right positive)."""
    return math.atan(centre_point(road, s)[1])


def line_samples(near_m: float, far_m: float, count: int = 160) -> np.ndarray:
    """Forward distances from ``near_m`` to ``far_m``, evenly spaced in ``1/Y`` (evenly in image rows)."""
    inv = np.linspace(1.0 / near_m, 1.0 / far_m, count)
    return (1.0 / inv).astype(np.float32)
