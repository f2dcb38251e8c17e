"""Bringing masks and drawing geometry from a source resolution to the map's resolution."""

from __future__ import annotations

import cv2
import numpy as np


def to_output(mask: np.ndarray, output_size: tuple[int, int]) -> np.ndarray:
    """``mask`` (bool H×W) resized to ``output_size`` (width, height) with nearest-neighbour."""
    width, height = output_size
    if mask.shape == (height, width):
        return mask
    resized = cv2.resize(mask.view(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST_EXACT)
    return resized.view(np.bool_)


def scale_points(
    points: np.ndarray, source_shape: tuple[int, ...], output_size: tuple[int, int]
) -> np.ndarray:
    """(K, 2) (x, y) pixel coordinates of an H×W source mapped to the map's pixels (centres aligned)."""
    height, width = source_shape[:2]
    scale = np.array([output_size[0] / width, output_size[1] / height], np.float32)
    return ((np.asarray(points, np.float32) + 0.5) * scale - 0.5).astype(np.float32)
