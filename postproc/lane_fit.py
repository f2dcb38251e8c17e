"""A lane line as a smooth curve x(y), fitted robustly to its pixels, and the lane the vehicle is in.

The fit is a low-order polynomial x(y) by iteratively reweighted least squares on the line's row
means (one point per row, weighted by the row's pixel count; Tukey's biweight on residuals scaled by
their median absolute deviation), so a few stray pixels do not bend it. Outside the rows the line
covers, ``x_at`` extends it along its end tangents: a quadratic extrapolated far swings wildly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: Tukey biweight constant, in units of the residuals' robust scale (MAD × 1.4826).
_TUKEY_C = 4.685
_IRLS_ROUNDS = 3


@dataclass(frozen=True, slots=True)
class LineFit:
    """x = c0 + c1·y + c2·y² … over rows ``top``..``bottom`` (pixels of the map the line was found in)."""

    coefficients: tuple[float, ...]
    top: float
    bottom: float

    def x_at(self, ys: np.ndarray | float) -> np.ndarray:
        """x at rows ``ys``; beyond the covered rows, along the tangent at the nearer end."""
        ys = np.asarray(ys, dtype=np.float64)
        inside = np.clip(ys, self.top, self.bottom)
        slope = _horner([k * c for k, c in enumerate(self.coefficients)][1:], inside)
        return _horner(self.coefficients, inside) + slope * (ys - inside)

    def scaled(self, sx: float, sy: float) -> LineFit:
        """The same curve in pixels of an image ``sx``× wider and ``sy``× taller (pixel centres aligned)."""
        # y_map = a + b·y with a = 0.5 / sy - 0.5, b = 1 / sy; x = (x_map + 0.5)·sx - 0.5
        a, b = 0.5 / sy - 0.5, 1.0 / sy
        composed = [0.0] * len(self.coefficients)
        for k, c in enumerate(self.coefficients):  # c·(a + b·y)^k, expanded
            for j in range(k + 1):
                composed[j] += c * math.comb(k, j) * a ** (k - j) * b**j
        values = [v * sx for v in composed]
        values[0] += 0.5 * sx - 0.5
        return LineFit(tuple(values), (self.top + 0.5) * sy - 0.5, (self.bottom + 0.5) * sy - 0.5)


def _horner(coefficients: Sequence[float], ys: np.ndarray) -> np.ndarray:
    """c0 + c1·y + c2·y² … at ``ys`` (0 for no coefficient)."""
    out = np.zeros_like(ys, dtype=np.float64)
    for c in reversed(coefficients):
        out = out * ys + c
    return out


def _weighted_fit(rows: np.ndarray, means: np.ndarray, weights: np.ndarray, degree: int) -> np.ndarray:
    """Least-squares coefficients (low order first) of a polynomial of ``degree`` in rows centred on
    their mean (for conditioning), converted back to plain powers of the row."""
    centre = float(rows.mean())
    t = rows - centre
    vander = t[:, None] ** np.arange(degree + 1)[None, :]
    weighted = vander * (weights**2)[:, None]  # the normal equations of the weighted least squares
    try:
        solved = np.linalg.solve(weighted.T @ vander, weighted.T @ means)
    except np.linalg.LinAlgError:  # rows too few or all weight on too few of them
        solved = np.linalg.lstsq(vander * weights[:, None], means * weights, rcond=None)[0]
    plain = np.zeros(degree + 1)
    for k, c in enumerate(solved):  # c·(y - centre)^k, expanded
        for j in range(k + 1):
            plain[j] += c * math.comb(k, j) * (-centre) ** (k - j)
    return plain


def _median(values: np.ndarray) -> float:
    """``np.median`` of a 1-D float array without NaNs, to the last bit, without its generic overhead
    (the fit's scale is two medians a round, of a hundred values)."""
    n = values.size
    k = n // 2
    if n % 2:
        return float(np.partition(values, k)[k])
    low, high = np.partition(values, (k - 1, k))[k - 1 : k + 1]
    return float((low + high) / 2)


def _row_means(xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The distinct rows of a line's pixels, ascending, with the mean x and the pixel count of each."""
    if np.issubdtype(ys.dtype, np.integer) and ys.size and ys.min() >= 0:  # pixel rows: no sort needed
        counts = np.bincount(ys)
        rows = np.flatnonzero(counts)
        return rows, np.bincount(ys, weights=xs)[rows] / counts[rows], counts[rows]
    rows, inverse, counts = np.unique(ys, return_inverse=True, return_counts=True)
    return rows, np.bincount(inverse, weights=xs) / counts, counts


def fit_line(xs: np.ndarray, ys: np.ndarray, degree: int = 2) -> LineFit:
    """The robust fit of one line's pixels (see the module docstring); the degree drops for a line of
    few rows (linear under 8 distinct rows, constant for one)."""
    rows, means, counts = _row_means(np.asarray(xs, np.float64), np.asarray(ys))
    degree = min(degree, 1 if rows.size < 8 else degree, rows.size - 1)
    top, bottom = float(rows[0]), float(rows[-1])
    if degree <= 0:
        return LineFit((float(means.mean()),), top, bottom)
    rows = rows.astype(np.float64)
    base = np.sqrt(counts.astype(np.float64))
    coefficients = _weighted_fit(rows, means, base, degree)
    for _ in range(_IRLS_ROUNDS):
        residuals = means - _horner(coefficients, rows)
        scale = 1.4826 * _median(np.abs(residuals - _median(residuals)))
        if scale < 1e-6:
            break
        u = residuals / (_TUKEY_C * max(scale, 0.5))
        tukey = np.where(np.abs(u) < 1, (1 - u**2) ** 2, 0.0)
        if np.count_nonzero(tukey) <= degree:
            break
        coefficients = _weighted_fit(rows, means, base * tukey, degree)
    return LineFit(tuple(float(c) for c in coefficients), top, bottom)


def ego_lane(pairs: Sequence[tuple[LineFit, LineFit]], shape: tuple[int, int]) -> int | None:
    """The index of the lane (given by its left and right lines' fits) under the bottom centre of a
    ``shape`` (H, W) image, the vehicle's own for a forward camera; None when no lane is there."""
    height, width = shape
    bottom, centre = height - 1.0, (width - 1) / 2
    for index, (left, right) in enumerate(pairs):
        if float(left.x_at(bottom)) <= centre < float(right.x_at(bottom)):
            return index
    return None
