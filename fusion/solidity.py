"""Solidity of a region: its area over the area of its convex hull, both counted in pixels.

Area is the region's pixel count. The hull is the convex hull of its pixel centres, and its area is
the number of pixel centres (lattice points) inside it or on its boundary, counted exactly row by
row. Every pixel of the region is such a point, so the hull never counts fewer pixels than the region:
solidity is in (0, 1] for a non-empty mask (0 for an empty one), and exactly 1 for a digitally convex
one (a filled triangle, a rectangle), whatever its size.
"""

from __future__ import annotations

import cv2
import numpy as np

_EPS = 1e-9


def _hull_points(mask: np.ndarray) -> np.ndarray | None:
    """Convex hull vertices (K, 2) float64 of the pixel centres of ``mask``; None when it is empty."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    crop = np.ascontiguousarray(mask[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]).view(np.uint8)
    contours, _ = cv2.findContours(crop, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    hull = cv2.convexHull(np.concatenate(contours)).reshape(-1, 2).astype(np.float64)
    return hull + np.array([cols[0], rows[0]], np.float64)


def lattice_points_in_polygon(vertices: np.ndarray) -> int:
    """Integer points inside or on a convex polygon (K, 2) (x, y), counted row by row."""
    p = np.asarray(vertices, np.float64).reshape(-1, 2)
    q = np.roll(p, -1, axis=0)
    ys = np.arange(np.ceil(p[:, 1].min() - _EPS), np.floor(p[:, 1].max() + _EPS) + 1)[:, None]
    dy = q[:, 1] - p[:, 1]
    on_edge_rows = (ys >= np.minimum(p[:, 1], q[:, 1]) - _EPS) & (ys <= np.maximum(p[:, 1], q[:, 1]) + _EPS)
    sloped = np.abs(dy) > _EPS
    t = np.where(sloped, (ys - p[:, 1]) / np.where(sloped, dy, 1.0), 0.0)
    x_cross = p[:, 0] + t * (q[:, 0] - p[:, 0])
    x_lo = np.where(sloped, x_cross, np.minimum(p[:, 0], q[:, 0]))
    x_hi = np.where(sloped, x_cross, np.maximum(p[:, 0], q[:, 0]))
    left = np.where(on_edge_rows, x_lo, np.inf).min(axis=1)
    right = np.where(on_edge_rows, x_hi, -np.inf).max(axis=1)
    counts = np.floor(right + _EPS) - np.ceil(left - _EPS) + 1
    return int(counts.clip(min=0).sum())


def convex_hull_area(mask: np.ndarray) -> int:
    """Pixels of ``mask`` (bool H×W)'s convex hull: pixel centres inside or on it; 0 when empty."""
    hull = _hull_points(mask)
    return 0 if hull is None else lattice_points_in_polygon(hull)


def solidity(mask: np.ndarray) -> float:
    """Area / convex-hull area of ``mask`` (bool H×W): 1 for a convex region, lower for a ragged one."""
    area = int(np.count_nonzero(mask))
    if area == 0:
        return 0.0
    return area / max(area, convex_hull_area(mask))
