"""Smooth random textures (asphalt grain, patches, sky, skyline), made once per seed and cached.

They are sampled by ground or sky coordinates (bilinear, wrapping), so a texture stays put on the
road while the car drives and shows no texel blocks close to the camera.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

TEXTURE_SIZE = 256
BANK = 8
"""Textures per kind: a seed picks one of these and an offset into it (making one costs milliseconds)."""


def pick(seed: int) -> tuple[int, float]:
    """The texture of the bank and the offset (texels) that stand for ``seed``."""
    return seed % BANK, float((seed // BANK) * 97 % TEXTURE_SIZE)


def wrap(x: np.ndarray, period: float) -> np.ndarray:
    """``x`` modulo ``period`` in ``[0, period)`` (much faster than ``np.mod`` on floats)."""
    return x - np.floor(x * np.float32(1.0 / period)) * np.float32(period)


@lru_cache(maxsize=64)
def noise_2d(seed: int, blur: float, size: int = TEXTURE_SIZE) -> np.ndarray:
    """A tileable ``size x size`` noise, blurred by ``blur`` texels, scaled to unit deviation, float32."""
    rng = np.random.default_rng([seed, 7919])
    base = rng.standard_normal((size, size)).astype(np.float32)
    if blur > 0:
        tiled = np.tile(base, (3, 3))
        tiled = cv2.GaussianBlur(tiled, (0, 0), blur)
        base = np.ascontiguousarray(tiled[size : 2 * size, size : 2 * size])
    base -= base.mean()
    base /= max(float(base.std()), 1e-6)
    base.setflags(write=False)
    return base


@lru_cache(maxsize=32)
def noise_1d(seed: int, blur: float, size: int = 2048) -> np.ndarray:
    """A periodic 1-D noise of ``size`` samples, blurred, in [0, 1], float32."""
    rng = np.random.default_rng([seed, 104729])
    base = rng.standard_normal(size).astype(np.float32)
    tiled = np.tile(base, 3)[None, :]
    tiled = cv2.GaussianBlur(tiled, (0, 0), sigmaX=blur, sigmaY=0.1)[0]
    out = tiled[size : 2 * size]
    out = (out - out.min()) / max(float(out.max() - out.min()), 1e-6)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=4)
def sensor_noise(shape: tuple[int, ...], margin: int = 64) -> np.ndarray:
    """A fixed field of unit Gaussian noise a little larger than ``shape`` (frames take shifted windows)."""
    rng = np.random.default_rng(271828)
    field = rng.standard_normal((shape[0] + margin, shape[1] + margin, *shape[2:]), dtype=np.float32)
    field.setflags(write=False)
    return field


def sample(texture: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """A tileable texture at fractional texel coordinates, bilinear (``rows``, ``cols`` float32 arrays)."""
    h, w = texture.shape[:2]
    map_y = wrap(rows, h).astype(np.float32, copy=False)
    map_x = wrap(cols, w).astype(np.float32, copy=False)
    return cv2.remap(texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
