"""The coordinates of a mask's non-zero pixels, in row-major order, as ``np.nonzero`` gives them.

OpenCV's scan is an order of magnitude quicker than NumPy's on a sparse 2-D map such as a lane map
(benchmarks/RESULTS.md), and every frame asks several times.
"""

from __future__ import annotations

import cv2
import numpy as np


def nonzero_pixels(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.nonzero(mask)`` of a 2-D bool or uint8 array: (rows, columns), int64, row-major."""
    if mask.ndim != 2 or mask.dtype not in (np.bool_, np.uint8):
        return np.nonzero(mask)  # type: ignore[return-value]
    found = cv2.findNonZero(np.ascontiguousarray(mask).view(np.uint8))
    if found is None:
        empty = np.zeros(0, np.int64)
        return empty, empty.copy()
    xy = found.reshape(-1, 2).astype(np.int64)
    return xy[:, 1].copy(), xy[:, 0].copy()


def flat_nonzero(mask: np.ndarray) -> np.ndarray:
    """``np.flatnonzero(mask)`` of a 2-D bool or uint8 array (int64)."""
    rows, cols = nonzero_pixels(mask)
    return rows * mask.shape[1] + cols
