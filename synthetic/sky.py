"""The sky above the horizon: a gradient, soft clouds and a distant skyline, turning with the car.

Elevation and azimuth of the rays are smooth over the image, so they are computed on a grid of every
``GRID``-th pixel and interpolated (bilinear), which is exact to a small fraction of a pixel.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from synthetic import classes
from synthetic.camera import View
from synthetic.scene import Light
from synthetic.textures import noise_1d, noise_2d, pick, sample, wrap

CLOUD_TEXELS_PER_RAD = 60.0
SKYLINE_SAMPLES = 2048
GRID = 8


def ray_angles(view: View, rows: slice) -> tuple[np.ndarray, np.ndarray]:
    """Elevation above the ground plane and azimuth (right of the car's forward axis) of each pixel's ray."""
    width, _ = view.size
    start, stop = rows.start, rows.stop
    gu = np.append(np.arange(0, width, GRID, dtype=np.float64), width - 1)
    gv = np.append(np.arange(start, stop, GRID, dtype=np.float64), stop - 1)
    xn = (gu - view.K[0, 2]) / view.fx
    yn = (gv - view.K[1, 2]) / view.fy
    r = view.R
    dirs = [xn[None, :] * r[0, i] + yn[:, None] * r[1, i] + r[2, i] for i in range(3)]
    norm = np.sqrt(dirs[0] ** 2 + dirs[1] ** 2 + dirs[2] ** 2)
    elevation = np.arcsin(np.clip(dirs[2] / norm, -1, 1)).astype(np.float32)
    azimuth = np.arctan2(dirs[0], dirs[1]).astype(np.float32)
    # grid points sit at multiples of GRID plus a last one; map every pixel onto that grid
    u = np.arange(width, dtype=np.float32)
    v = np.arange(start, stop, dtype=np.float32)
    map_u = np.where(u <= gu[-2], u / GRID, (len(gu) - 2) + (u - gu[-2]) / max(gu[-1] - gu[-2], 1))
    map_v = np.where(
        v - start <= gv[-2] - start,
        (v - start) / GRID,
        (len(gv) - 2) + (v - gv[-2]) / max(gv[-1] - gv[-2], 1),
    )
    mx = np.broadcast_to(map_u[None, :], (len(v), width)).astype(np.float32)
    my = np.broadcast_to(map_v[:, None], (len(v), width)).astype(np.float32)
    el = cv2.remap(elevation, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    az = cv2.remap(azimuth, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return el, az


def shade_sky(view: View, light: Light, rows: slice) -> tuple[np.ndarray, np.ndarray]:
    """Colour and classes (sky, or vegetation for the skyline) of ``rows``, wherever a ray looks up."""
    elevation, azimuth = ray_angles(view, rows)
    bank, shift = pick(light.seed)
    azimuth += np.float32(light.heading_rad + shift)

    grad = np.sqrt(np.clip(elevation * np.float32(2.0), 0.0, 1.0))
    horizon = np.asarray(light.sky_horizon, np.float32)
    zenith = np.asarray(light.sky_zenith, np.float32)
    amount = None
    if light.cloudiness > 0:
        clouds = sample(
            noise_2d(100 + bank, 5.0),
            (elevation + np.float32(0.02)) * np.float32(CLOUD_TEXELS_PER_RAD * 3),
            azimuth * np.float32(CLOUD_TEXELS_PER_RAD),
        )
        threshold = np.float32(1.4 - 2.0 * light.cloudiness)
        amount = np.clip(clouds - threshold, 0.0, 0.9) * np.clip(elevation * np.float32(20.0), 0.0, 1.0)

    profile = noise_1d(bank, 14.0, SKYLINE_SAMPLES)
    index = (wrap(azimuth, 2 * math.pi) * np.float32(SKYLINE_SAMPLES / (2 * math.pi))).astype(np.int32)
    index %= SKYLINE_SAMPLES
    ridge = np.float32(light.skyline_height_rad) * (np.float32(0.25) + np.float32(0.75) * profile[index])
    skyline = elevation < ridge
    shade = np.float32(0.9) + np.float32(0.2) * profile[(index * 7) % SKYLINE_SAMPLES]
    white = horizon * np.float32(1.02)
    skyline_colour = np.asarray(light.skyline, np.float32)

    out = np.empty((3, *elevation.shape), np.float32)
    for c in range(3):
        acc = out[c]
        np.multiply(grad, zenith[c] - horizon[c], out=acc)
        acc += horizon[c]
        if amount is not None:
            acc += (white[c] - acc) * amount
        np.copyto(acc, shade * skyline_colour[c], where=skyline)
    cls = np.where(skyline, np.uint8(classes.VEGETATION), np.uint8(classes.SKY))
    return np.moveaxis(out, 0, -1), cls
