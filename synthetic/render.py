"""``render_frame``: one synthetic camera frame and its exact ground truth, from a ``SceneParams``.

Order of work: sky and skyline, the ground (road, paint, curbs, sidewalks, verges), shadows on the
ground, haze, then standing objects from far to near (each also writes the class map and covers the
lane truth), lane-line truth, and last the camera: exposure, white balance, optical blur and noise.
The result is a pure function of the parameters and the size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from synthetic import classes
from synthetic.camera import View, make_view
from synthetic.canvas import Canvas, fill_ground_polygons
from synthetic.config import DEFAULT_CONFIG, SyntheticConfig
from synthetic.errors import SyntheticError
from synthetic.ground import shade_ground
from synthetic.objects import drawables, shadow_polygons
from synthetic.scene import Light, SceneParams
from synthetic.sky import shade_sky
from synthetic.textures import sensor_noise
from synthetic.truth import lane_truth

MIN_SIZE = 16
BAND_ROWS = 48
"""Rows shaded at a time (about 2x faster than a whole image at 1280 wide: temporaries stay in cache)."""
CONTACT_DARKNESS = 0.55


@dataclass(frozen=True)
class SyntheticFrame:
    """A rendered frame and its ground truth, all at the rendered size."""

    bgr: np.ndarray
    """HxWx3 uint8."""
    road_mask: np.ndarray
    """HxW bool: drivable road surface (lane paint included) between the curbs, minus whatever covers it."""
    lane_instances: np.ndarray
    """HxW uint8: 0 none, ``k + 1`` for lane line ``k`` counted from the left (LaneNet's instance map)."""
    class_map: np.ndarray
    """HxW uint8 Cityscapes train ids (road 0, sidewalk 1, building 2, pole 5, vegetation 8, terrain 9,
    sky 10, car 13, truck 14, bus 15)."""
    markings: np.ndarray
    """HxW bool: pixels at least half covered by lane paint (dashes only where painted)."""
    lanes: np.ndarray
    """int32 ``(lines, len(h_samples))``: TuSimple x of each instance's line at each row, -2 if absent."""
    h_samples: np.ndarray
    """Rows of ``lanes`` (TuSimple's, scaled to the height)."""
    camera_matrix: np.ndarray
    """3x3 intrinsics used at this size."""

    def tusimple_label(self, raw_file: str) -> dict:
        """This frame's lanes as one line of a TuSimple label file."""
        return {
            "lanes": [[int(x) for x in lane] for lane in self.lanes],
            "h_samples": [int(r) for r in self.h_samples],
            "raw_file": raw_file,
        }


def check_size(size: tuple[int, int]) -> tuple[int, int]:
    """``size`` as two ints (width, height), or ``SyntheticError`` in one sentence."""
    try:
        width, height = (int(x) for x in size)
    except (TypeError, ValueError):
        raise SyntheticError(f"image size must be (width, height), got {size!r}") from None
    if width < MIN_SIZE or height < MIN_SIZE:
        raise SyntheticError(
            f"image size must be at least {MIN_SIZE}x{MIN_SIZE} pixels, got {width}x{height}"
        )
    return width, height


def _bands(start: int, stop: int) -> list[slice]:
    return [slice(r, min(r + BAND_ROWS, stop)) for r in range(start, stop, BAND_ROWS)]


def _horizon_rows(view: View) -> tuple[int, int]:
    """Rows ``[top, bottom)`` the horizon line crosses (clipped to the image)."""
    width, height = view.size
    ends = [view.horizon_row(0.0), view.horizon_row(width - 1.0)]
    ends = [e if math.isfinite(e) else (height if e > 0 else 0) for e in ends]
    top = int(np.clip(math.floor(min(ends)) - 1, 0, height))
    bottom = int(np.clip(math.ceil(max(ends)) + 2, 0, height))
    return top, bottom


def render_frame(
    params: SceneParams, size: tuple[int, int] = (1280, 720), config: SyntheticConfig = DEFAULT_CONFIG
) -> SyntheticFrame:
    """Draw a scene at ``size`` (width, height) with its road, class and lane truth."""
    width, height = check_size(size)
    view = make_view(params.camera, (width, height), config.near_m)
    light = params.light
    colour = np.zeros((height, width, 3), np.float32)
    class_map = np.full((height, width), classes.IGNORE, np.uint8)
    markings = np.zeros((height, width), bool)

    top, bottom = _horizon_rows(view)
    # rows below the horizon band all look down at the ground, rows above it all look up; both are
    # shaded in bands of rows small enough for their temporaries to stay in the CPU's cache
    for rows in _bands(0, bottom):
        sky_colour, sky_cls = shade_sky(view, light, rows)
        colour[rows] = sky_colour
        class_map[rows] = sky_cls
    shadow = _shadow_factor(view, params, height) if top < height else None
    for rows in _bands(top, height):
        g = shade_ground(view, params.road, light, rows, None if shadow is None else shadow[rows])
        np.copyto(colour[rows], g.colour, where=g.hit[..., None])
        np.copyto(class_map[rows], g.classes, where=g.hit)
        markings[rows] = g.markings

    canvas = Canvas(view, colour, class_map, light)
    for item in drawables(params, view):
        item.draw(canvas)
    occluded = canvas.occluded.astype(bool)
    markings &= ~occluded

    truth = lane_truth(view, params.road, occluded, config)
    bgr = _camera_response(colour, light, height)
    return SyntheticFrame(
        bgr=bgr,
        road_mask=class_map == classes.ROAD,
        lane_instances=truth.instances,
        class_map=class_map,
        markings=markings,
        lanes=truth.lanes,
        h_samples=truth.h_samples,
        camera_matrix=view.K.copy(),
    )


def _shadow_factor(view: View, params: SceneParams, height: int) -> np.ndarray | None:
    """Light left on the ground (1 lit, less under vehicles and in the sun's shadows), soft-edged."""
    sun_polys, contact_polys = shadow_polygons(params)
    if not sun_polys and not contact_polys:
        return None
    shape = (height, view.size[0])
    k = max(1, round(3 * height / 720)) | 1
    factor = np.ones(shape, np.float32)
    if sun_polys:
        sun = cv2.blur(fill_ground_polygons(view, sun_polys, shape), (k, k))
        factor -= sun.astype(np.float32) * np.float32(params.light.shadow_strength / 255)
    if contact_polys:
        contact = cv2.blur(fill_ground_polygons(view, contact_polys, shape), (k + 2, k + 2))
        factor *= 1 - contact.astype(np.float32) * np.float32(CONTACT_DARKNESS / 255)
    return factor


def _camera_response(colour: np.ndarray, light: Light, height: int) -> np.ndarray:
    """Exposure, white balance, optical blur and sensor noise; uint8 BGR."""
    gain = np.float32(light.exposure) * np.asarray(light.white_balance, np.float32)
    image = colour * gain
    sigma = light.blur_sigma_px_720 * height / 720
    if sigma > 0.05:
        image = cv2.GaussianBlur(image, (0, 0), sigma)
    if light.noise_sigma > 0:
        field = sensor_noise(image.shape)
        rng = np.random.default_rng([light.noise_seed, 31337])
        dy, dx = (int(v) for v in rng.integers(0, field.shape[0] - image.shape[0] + 1, 2))
        dx = dx % (field.shape[1] - image.shape[1] + 1)
        noise = field[dy : dy + image.shape[0], dx : dx + image.shape[1]]
        cv2.scaleAdd(noise, float(light.noise_sigma), image, dst=image)
    image += np.float32(0.5)
    np.clip(image, 0, 255, out=image)
    return image.astype(np.uint8)
