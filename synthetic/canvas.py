"""Where vertical objects are drawn: the colour image, the class map and the occlusion mask together.

Each polygon is filled into all three with the same pixels (OpenCV's 8-connected fill at 1/16 pixel
precision), so what is drawn over the road is exactly what the ground truth removes.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from synthetic.camera import View
from synthetic.scene import Colour, Light

SHIFT = 4
SCALE = 1 << SHIFT
LIMIT = 1.0e5
"""Pixel coordinates are clipped to +-LIMIT before fixed point (a point just past the near plane)."""


def fixed_point(uv: np.ndarray) -> np.ndarray:
    """Pixel coordinates as OpenCV's fixed-point int32 points (``shift=SHIFT``)."""
    return np.rint(np.minimum(np.maximum(uv, -LIMIT), LIMIT) * SCALE).astype(np.int32)


class Canvas:
    """The image being painted back to front, its class map and what covers the ground."""

    def __init__(self, view: View, colour: np.ndarray, class_map: np.ndarray, light: Light) -> None:
        self.view = view
        self.colour = colour
        self.class_map = class_map
        self.occluded = np.zeros(class_map.shape, np.uint8)
        self.light = light
        az, el = light.sun_azimuth_rad, light.sun_elevation_rad
        self.sun = (math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el))
        self._horizon = tuple(light.sky_horizon)

    def shade(self, colour: Colour, normal: np.ndarray | None, distance: float) -> tuple[float, ...]:
        """A surface colour lit for its normal (sun and sky) and faded by haze at ``distance``."""
        scale = 1.0
        if normal is not None:
            strength = self.light.shadow_strength
            sun = self.sun
            diffuse = max(0.0, normal[0] * sun[0] + normal[1] * sun[1] + normal[2] * sun[2])
            lit = (1 - strength) + strength * diffuse / max(math.sin(self.light.sun_elevation_rad), 0.25)
            scale = min(lit, 1.35) * (0.86 + 0.14 * normal[2])
        fog = 1.0 - math.exp(-max(distance, 0.0) / self.light.haze_m)
        return tuple(
            float(c * scale + (h - c * scale) * fog) for c, h in zip(colour, self._horizon, strict=True)
        )

    def fill(self, points: np.ndarray, colour: tuple[float, ...], cls: int | None) -> bool:
        """Fill a car-frame polygon ``(N, 3)``; with a class it also covers the ground truth."""
        uv = self.view.polygon(points)
        if uv is None:
            return False
        pts = [fixed_point(uv)]
        cv2.fillPoly(self.colour, pts, colour, cv2.LINE_8, SHIFT)
        if cls is not None:
            cv2.fillPoly(self.class_map, pts, int(cls), cv2.LINE_8, SHIFT)
            cv2.fillPoly(self.occluded, pts, 1, cv2.LINE_8, SHIFT)
        return True

    def fill_many(self, polygons: np.ndarray, colour: tuple[float, ...]) -> None:
        """Fill car-frame quads ``(M, 4, 3)`` wholly in front of the near plane, image only (details)."""
        if len(polygons) == 0:
            return
        uv, z = self.view.project(polygons)
        keep = np.all(z > self.view.near_m, axis=1)
        if not keep.any():
            return
        for quad in fixed_point(uv[keep]):  # one by one: a multi-polygon fill is even-odd
            cv2.fillPoly(self.colour, [quad], colour, cv2.LINE_8, SHIFT)

    def disc(self, centre: np.ndarray, radius_m: float, colour: tuple[float, ...], cls: int) -> bool:
        """A sphere-like blob (a tree crown) seen as an ellipse; skipped when too close to the camera."""
        uv, z = self.view.project(centre[None, :])
        depth = float(z[0])
        if depth < radius_m + self.view.near_m:
            return False
        axes = (self.view.fx * radius_m / depth, self.view.fy * radius_m / depth)
        if max(axes) > LIMIT:
            return False
        c = fixed_point(uv[0])
        ax = tuple(round(a * SCALE) for a in axes)
        args = ((int(c[0]), int(c[1])), ax, 0.0, 0.0, 360.0)
        cv2.ellipse(self.colour, *args, colour, -1, cv2.LINE_8, SHIFT)
        cv2.ellipse(self.class_map, *args, int(cls), -1, cv2.LINE_8, SHIFT)
        cv2.ellipse(self.occluded, *args, 1, -1, cv2.LINE_8, SHIFT)
        return True


def fill_ground_polygons(view: View, polygons: list[np.ndarray], shape: tuple[int, int]) -> np.ndarray:
    """A uint8 mask (255 inside) of ground polygons given as car-frame ``(N, 2)`` points."""
    mask = np.zeros(shape, np.uint8)
    for poly in polygons:  # one by one: a multi-polygon fill is even-odd, overlaps would cancel
        ground = np.concatenate([poly, np.zeros((len(poly), 1))], axis=1)
        uv = view.polygon(ground)
        if uv is not None:
            cv2.fillPoly(mask, [fixed_point(uv)], 255, cv2.LINE_8, SHIFT)
    return mask
