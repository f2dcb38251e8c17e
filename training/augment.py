"""Augmentation as pure numpy functions of a ``numpy.random.Generator``: geometry and colour.

Geometry is one affine warp per sample (scaling, rotation about the centre, and the crop window, in
one matrix), applied to the image with bilinear and to the label map with nearest-neighbour
sampling, so labels stay labels; whatever falls outside the source is filled (255 = ignored for
Cityscapes train ids, 0 = no lane for lane instances). Colour changes only touch the image.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

IGNORE = 255


def crop_size_at(step: int, steps: int, crop_min: int, crop_max: int, stages: int) -> int:
    """The square crop of training step ``step`` of ``steps``: ``stages`` equal stages from ``crop_min``
    to ``crop_max`` (each a multiple of 8, as ENet needs), the last stage at ``crop_max``."""
    if stages <= 1 or crop_min == crop_max:
        return crop_max
    stage = min(stages - 1, step * stages // max(steps, 1))
    size = crop_min + (crop_max - crop_min) * stage / (stages - 1)
    return round(size / 8.0) * 8


def random_affine(
    rng: np.random.Generator,
    src_size: tuple[int, int],
    out_size: tuple[int, int],
    scale_range: tuple[float, float],
    rotation_deg: float,
) -> np.ndarray:
    """A 2x3 source -> output matrix: scale by ``U(scale_range)``, rotate by ``U(+-rotation_deg)``
    about the scaled image's centre, then cut an ``out_size`` (width, height) window at a uniformly
    random place; where the window is larger than the scaled image, the image lies at a random place
    inside it instead."""
    width, height = src_size
    out_w, out_h = out_size
    scale = float(rng.uniform(*scale_range))
    angle = math.radians(float(rng.uniform(-rotation_deg, rotation_deg))) if rotation_deg > 0 else 0.0
    sw, sh = width * scale, height * scale
    # whole-pixel offsets: at scale 1 without rotation a crop is an exact copy
    x0 = round(float(rng.uniform(min(0.0, sw - out_w), max(0.0, sw - out_w))))
    y0 = round(float(rng.uniform(min(0.0, sh - out_h), max(0.0, sh - out_h))))
    cos, sin = math.cos(angle), math.sin(angle)
    rot = np.array([[cos, -sin], [sin, cos]])
    centre = np.array([sw / 2.0, sh / 2.0])
    matrix = np.empty((2, 3))
    matrix[:, :2] = rot * scale
    matrix[:, 2] = centre - rot @ centre - (x0, y0)
    return matrix


def warp_pair(
    image: np.ndarray, label: np.ndarray, matrix: np.ndarray, out_size: tuple[int, int], label_fill: int
) -> tuple[np.ndarray, np.ndarray]:
    """(image, label) warped by ``matrix`` into ``out_size`` (width, height): the image bilinear with
    black outside, the label nearest-neighbour with ``label_fill`` outside."""
    image = cv2.warpAffine(
        image, matrix, out_size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0)
    )
    label = cv2.warpAffine(
        label,
        matrix,
        out_size,
        flags=cv2.INTER_NEAREST,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=label_fill,
    )
    return image, label


def colour_jitter(
    rng: np.random.Generator,
    image: np.ndarray,
    brightness: float,
    contrast: float,
    saturation: float,
    hue_deg: float,
) -> np.ndarray:
    """A BGR uint8 image with random brightness, contrast and saturation factors (uniform in
    ``1 +- value``) and a hue shift (uniform in ``+- hue_deg``), in that order."""
    b, c, s = (float(rng.uniform(1 - v, 1 + v)) for v in (brightness, contrast, saturation))
    shift = float(rng.uniform(-hue_deg, hue_deg))
    out = image.astype(np.float32) * b
    grey = out @ np.array([0.114, 0.587, 0.299], np.float32)  # BGR luma weights
    out = (out - grey.mean()) * c + grey.mean()
    grey = out @ np.array([0.114, 0.587, 0.299], np.float32)
    out = grey[..., None] + (out - grey[..., None]) * s
    out = np.clip(out + 0.5, 0, 255).astype(np.uint8)
    if shift:
        hsv = cv2.cvtColor(out, cv2.COLOR_BGR2HSV)  # OpenCV's hue: 0..179, 2 degrees a step
        hsv[..., 0] = ((hsv[..., 0].astype(np.int16) + round(shift / 2.0)) % 180).astype(np.uint8)
        out = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)
    return out


def dim(rng: np.random.Generator, image: np.ndarray, dim_range: tuple[float, float]) -> np.ndarray:
    """A BGR uint8 image scaled in brightness by a factor uniform in ``dim_range``."""
    factor = float(rng.uniform(*dim_range))
    return np.clip(image.astype(np.float32) * factor + 0.5, 0, 255).astype(np.uint8)
