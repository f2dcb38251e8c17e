"""The flat ground, shaded per pixel: road, lane paint, curbs, sidewalks and verges, with exact classes.

Every pixel's ray is intersected with the ground; its lateral distance from the centreline decides what
is there. Edges and paint are box-filtered over the pixel's footprint on the ground, so far lines fade
instead of flickering; the class and the paint truth are those of the pixel's centre (paint: at least
half the pixel painted). Colours are mixed once, as per-pixel weights of the surfaces times a matrix
of their base colours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synthetic import classes
from synthetic.camera import View, pixel_rays
from synthetic.road import lateral
from synthetic.scene import DASHED, Light, Road
from synthetic.textures import TEXTURE_SIZE, noise_2d, pick, sample, wrap

GRAIN_PER_M = 14.0
PATCH_PER_M = 0.7
WEAR_PER_M = 5.0
TYRE_TRACK_M = 0.85
"""Distance of the worn tyre tracks from a lane's centre."""
ASPHALT_GRAIN = 0.14
"""Relative brightness deviation of the asphalt's fine grain."""
ASPHALT_PATCH = 0.05
"""... and of its metre-scale patches (repairs, wear)."""
TYRE_TRACK_DARK = 0.06
"""How much darker the worn tyre tracks are."""
TILE_M = 0.6
CURB_BLOCK_M = 1.0
CURB_FACE = 0.45
"""Share of the curb's width that is its (darker) vertical face."""


@dataclass(frozen=True)
class Ground:
    """Shaded ground over a block of image rows; values outside ``hit`` are meaningless."""

    rows: slice
    hit: np.ndarray
    """The pixel's ray meets the ground (it is below the horizon)."""
    depth: np.ndarray
    """Camera depth of the ground point, metres."""
    colour: np.ndarray
    classes: np.ndarray
    markings: np.ndarray
    """Lane paint covers at least half the pixel."""


def _step(edge: np.ndarray | float, a: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Fraction of a pixel of width ``footprint`` centred at ``a`` that lies below ``edge``."""
    return np.clip((edge - a) / footprint + np.float32(0.5), 0.0, 1.0)


def _dash_integral(x: np.ndarray, period: float, dash: float) -> np.ndarray:
    """Length of paint in ``[0, x]`` of a pattern of ``dash`` paint every ``period`` metres."""
    return np.floor(x * np.float32(1 / period)) * np.float32(dash) + np.minimum(
        wrap(x, period), np.float32(dash)
    )


def _joints(along: np.ndarray, across: np.ndarray | None, foot: np.ndarray, period: float, width: float):
    """Grout lines of tiles of ``period`` metres, 0..1, fading where pixels are larger than the grout."""
    on = wrap(along, period) < width
    if across is not None:
        on |= wrap(across, period) < width
    return on * np.minimum(np.float32(width) / foot, np.float32(1.0))


def _phase(road: Road, period: float) -> np.float32:
    """The odometer modulo a pattern's period (kept small so float32 stays exact)."""
    return np.float32(road.odometer_m % period)


def shade_ground(
    view: View, road: Road, light: Light, rows: slice, shadow: np.ndarray | None = None
) -> Ground:
    """Ground colour (lit, ``shadow``'s factor, haze; before exposure), classes and paint of ``rows``."""
    dx, dy, dz = pixel_rays(view, rows)
    hit = dz < np.float32(-1e-5)
    depth = np.float32(view.height_m) / np.where(hit, -dz, np.float32(1e-5))
    x = depth * dx
    y = depth * dy
    d = lateral(road, x, y)
    a = np.abs(d)
    foot = np.maximum(depth / np.float32(view.fx), np.float32(1e-4))
    foot_s = np.minimum(depth * depth / np.float32(view.height_m * view.fy), np.float32(1e4))
    foot_zone = np.maximum(foot, foot_s * np.float32(0.05))
    fade = np.float32(1.0) / (np.float32(1.0) + foot_s * np.float32(GRAIN_PER_M))

    bank, shift = pick(road.texture_seed)
    across = d + np.float32(shift)
    grain = sample(
        noise_2d(3 * bank, 0.8),
        (y + _phase(road, TEXTURE_SIZE / GRAIN_PER_M)) * np.float32(GRAIN_PER_M),
        across * np.float32(GRAIN_PER_M),
    )
    grain *= fade
    patch = sample(
        noise_2d(3 * bank + 1, 2.5),
        (y + _phase(road, TEXTURE_SIZE / PATCH_PER_M)) * np.float32(PATCH_PER_M),
        across * np.float32(PATCH_PER_M),
    )

    half = np.float32(road.half_width_m)
    e_face = half + np.float32(CURB_FACE * road.curb_m)
    e_curb = half + np.float32(road.curb_m)
    walk_left, walk_right = (np.float32(w) for w in road.sidewalk_m)
    e_walk = e_curb + np.where(d >= 0, walk_right, walk_left)

    lw = np.float32(road.lane_width_m)
    lane_pos = wrap(d + np.float32(road.lanes / 2.0) * lw, road.lane_width_m) - lw / 2
    track = np.exp(-(((np.abs(lane_pos) - np.float32(TYRE_TRACK_M)) * np.float32(1 / 0.35)) ** 2))
    tiles = _joints(y + _phase(road, TILE_M), d, foot_zone, TILE_M, 0.05)
    blocks = _joints(y + _phase(road, CURB_BLOCK_M), None, foot_zone, CURB_BLOCK_M, 0.03)

    coverage = _paint_coverage(road, d, y, foot, foot_s)
    wear = sample(
        noise_2d(3 * bank + 2, 1.2),
        (y + _phase(road, TEXTURE_SIZE / WEAR_PER_M)) * np.float32(WEAR_PER_M),
        across * np.float32(WEAR_PER_M * 2),
    )
    paint = coverage * np.clip(1.0 - np.float32(road.paint_wear) * (0.5 + 0.35 * wear), 0.4, 1.0)

    # surface weights, innermost first: paint, asphalt, curb face, curb top, sidewalk, terrain
    rest = 1.0 - paint
    weights = [paint * (1 + 0.03 * grain)]
    for edge, texture in (
        (half, 1 + ASPHALT_GRAIN * grain + ASPHALT_PATCH * patch - TYRE_TRACK_DARK * track),
        (e_face, 1 + 0.04 * grain - 0.15 * blocks),
        (e_curb, 1 + 0.04 * grain - 0.15 * blocks),
        (e_walk, 1 + 0.05 * grain + 0.04 * patch - 0.12 * tiles),
    ):
        inside = _step(edge, a, foot_zone)
        weights.append(rest * inside * texture)
        rest = rest * (1.0 - inside)
    weights.append(rest * (1 + 0.16 * patch + 0.12 * grain))
    palette = np.array(
        [road.paint, road.asphalt, [c * 0.7 for c in road.curb], road.curb, road.sidewalk, road.terrain],
        np.float32,
    )
    fog = np.float32(1.0) - np.exp(depth * np.float32(-1.0 / light.haze_m))
    keep = np.float32(1.0) - fog
    if shadow is not None:
        keep *= shadow
    colour = _mix(weights, palette, keep, fog, np.asarray(light.sky_horizon, np.float32))

    cls = np.full(d.shape, classes.TERRAIN, np.uint8)
    cls[a <= e_walk] = classes.SIDEWALK
    cls[a <= half] = classes.ROAD
    markings = (coverage >= 0.5) & hit
    return Ground(rows, hit, depth, colour, cls, markings)


def _mix(weights: list[np.ndarray], palette: np.ndarray, keep: np.ndarray, fog: np.ndarray, far: np.ndarray):
    """``keep * sum(weights[i] * palette[i]) + fog * far`` per channel, as an ``(..., 3)`` view."""
    out = np.empty((3, *keep.shape), np.float32)
    for c in range(3):
        acc = out[c]
        np.multiply(weights[0], palette[0, c], out=acc)
        for w, row in zip(weights[1:], palette[1:], strict=True):
            acc += w * row[c]
        acc *= keep
        acc += fog * far[c]
    return np.moveaxis(out, 0, -1)


def _paint_coverage(road: Road, d: np.ndarray, y: np.ndarray, foot: np.ndarray, foot_s: np.ndarray):
    """Fraction of each pixel covered by lane paint (nearest line only; lines are metres apart)."""
    lw = np.float32(road.lane_width_m)
    first = np.float32(road.line_offset_m(0))
    nearest = np.clip(np.rint((d - first) / lw), 0, road.lanes)
    k = nearest.astype(np.int32)
    dist = np.abs(d - (first + nearest * lw))
    half_w = (np.asarray(road.line_width_m, np.float32) / 2)[k]
    lo = np.maximum(dist - foot / 2, -half_w)
    hi = np.minimum(dist + foot / 2, half_w)
    across = np.maximum(hi - lo, np.float32(0.0)) / foot
    dashed = np.asarray([style == DASHED for style in road.line_styles])
    if not dashed.any():
        return across
    period = road.dash_m + road.gap_m
    along = y + _phase(road, period)
    half_s = foot_s / 2
    lengthwise = (
        _dash_integral(along + half_s, period, road.dash_m)
        - _dash_integral(along - half_s, period, road.dash_m)
    ) / foot_s
    return across * np.where(dashed[k], np.clip(lengthwise, 0.0, 1.0), np.float32(1.0))
