"""A lane line as a smooth curve x(y), fitted robustly to its pixels, and the lane the vehicle is in.

The fit is a low-order polynomial x(y) by iteratively reweighted least squares on the line's row
means (one point per row, weighted by the row's pixel count; Tukey's biweight on residuals scaled by
their median absolute deviation), so a few stray pixels do not bend it. Outside the rows the line
covers, ``x_at`` extends it along its end tangents: a quadratic extrapolated far swings wildly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: Tukey biweight constant, in units of the residuals' robust scale (MAD × 1.4826).
_TUKEY_C = 4.685
_IRLS_ROUNDS = 4


@dataclass(frozen=True, slots=True)
class LineFit:
    """x = c0 + c1·y + c2·y² … over rows ``top``..``bottom`` (pixels of the map the line was found in)."""

    coefficients: tuple[float, ...]
    top: float
    bottom: float

    def x_at(self, ys: np.ndarray | float) -> np.ndarray:
        """x at rows ``ys``; beyond the covered rows, along the tangent at the nearer end."""
        poly = np.polynomial.Polynomial(self.coefficients)
        ys = np.asarray(ys, dtype=np.float64)
        inside = np.clip(ys, self.top, self.bottom)
        slope = poly.deriv()(inside) if len(self.coefficients) > 1 else np.zeros_like(inside)
        return poly(inside) + slope * (ys - inside)

    def scaled(self, sx: float, sy: float) -> LineFit:
        """The same curve in pixels of an image ``sx``× wider and ``sy``× taller (pixel centres aligned)."""
        poly = np.polynomial.Polynomial(self.coefficients)
        # y_map = (y + 0.5) / sy - 0.5, x = (x_map + 0.5) * sx - 0.5
        composed = poly(np.polynomial.Polynomial([0.5 / sy - 0.5, 1.0 / sy]))
        coefficients = (composed + 0.5) * sx - 0.5
        values = tuple(float(c) for c in coefficients.coef)
        values = values + (0.0,) * (len(self.coefficients) - len(values))
        return LineFit(values, (self.top + 0.5) * sy - 0.5, (self.bottom + 0.5) * sy - 0.5)


def fit_line(xs: np.ndarray, ys: np.ndarray, degree: int = 2) -> LineFit:
    """The robust fit of one line's pixels (see the module docstring); the degree drops for a line of
    few rows (linear under 8 distinct rows, constant for one)."""
    rows, inverse, counts = np.unique(ys, return_inverse=True, return_counts=True)
    means = np.bincount(inverse, weights=np.asarray(xs, np.float64)) / counts
    degree = min(degree, 1 if rows.size < 8 else degree, rows.size - 1)
    top, bottom = float(rows[0]), float(rows[-1])
    if degree <= 0:
        return LineFit((float(means.mean()),), top, bottom)
    base = np.sqrt(counts.astype(np.float64))
    weights = base
    poly = np.polynomial.Polynomial.fit(rows, means, degree, w=weights).convert()
    for _ in range(_IRLS_ROUNDS):
        residuals = means - poly(rows)
        scale = 1.4826 * np.median(np.abs(residuals - np.median(residuals)))
        if scale < 1e-6:
            break
        u = residuals / (_TUKEY_C * max(scale, 0.5))
        tukey = np.where(np.abs(u) < 1, (1 - u**2) ** 2, 0.0)
        if np.count_nonzero(tukey) <= degree:
            break
        weights = base * tukey
        poly = np.polynomial.Polynomial.fit(rows, means, degree, w=weights).convert()
    coefficients = tuple(float(c) for c in poly.coef) + (0.0,) * (degree + 1 - poly.coef.size)
    return LineFit(coefficients, top, bottom)


def ego_lane(pairs: Sequence[tuple[LineFit, LineFit]], shape: tuple[int, int]) -> int | None:
    """The index of the lane (given by its left and right lines' fits) under the bottom centre of a
    ``shape`` (H, W) image, the vehicle's own for a forward camera; None when no lane is there."""
    height, width = shape
    bottom, centre = height - 1.0, (width - 1) / 2
    for index, (left, right) in enumerate(pairs):
        if float(left.x_at(bottom)) <= centre < float(right.x_at(bottom)):
            return index
    return None
