"""Bayer mosaics: what a colour camera's raw sensor records of a BGR image (ATLASCAR2 records raw Bayer)."""

from __future__ import annotations

import numpy as np

from synthetic.errors import SyntheticError

PATTERNS = ("rggb", "bggr", "gbrg", "grbg")
_CHANNEL = {"b": 0, "g": 1, "r": 2}
_CELL = ((0, 0), (0, 1), (1, 0), (1, 1))


def bayer_mosaic(bgr: np.ndarray, pattern: str = "rggb") -> np.ndarray:
    """The single-channel mosaic of a BGR image; ``pattern`` is ROS's top-left 2x2 cell read row by row.

    ``bayer_rggb8`` means R G / G B: even rows alternate red and green, odd rows green and blue.
    """
    if pattern not in PATTERNS:
        raise SyntheticError(f"Bayer pattern must be one of {', '.join(PATTERNS)}, got {pattern!r}")
    if bgr.ndim != 3 or bgr.shape[2] != 3:
        raise SyntheticError(f"a Bayer mosaic needs an HxWx3 BGR image, got shape {bgr.shape}")
    out = np.empty(bgr.shape[:2], dtype=bgr.dtype)
    for letter, (dy, dx) in zip(pattern, _CELL, strict=True):
        out[dy::2, dx::2] = bgr[dy::2, dx::2, _CHANNEL[letter]]
    return out
