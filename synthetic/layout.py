"""Drives: a seed becomes a whole drive (road, traffic, roadside, light), and frame ``i`` of it a scene.

A drive's constant choices (lanes, camera, colours, sun) come from the seed; its road and roadside are
drawn in stretches of ``segment_m`` metres, each from the seed and the stretch's number alone, and
traffic in each lane in stretches of that lane's own moving frame. So ``drive_scene(seed, i)`` is the
same whatever the drive's length and needs no earlier frame: frames can be rendered in any order, by
any process. Time is ``i / fps``; the car drives at a constant speed, wanders a little in its lane, and
its camera pitches and rolls with the road.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synthetic.config import DEFAULT_CONFIG, SyntheticConfig
from synthetic.errors import SyntheticError
from synthetic.scene import (
    DASHED,
    SOLID,
    Building,
    Camera,
    Colour,
    Light,
    Pole,
    Road,
    SceneParams,
    Tree,
    Vehicle,
)

FIT_RANGE_M = 120.0
VIEW_BEHIND_M = 20.0
VIEW_AHEAD_M = 170.0
EGO_LANE_SURGE_M = 2.5
"""Vehicles in the car's own lane drift this much back and forth relative to it."""
TRAFFIC_GAP_M = 2 * EGO_LANE_SURGE_M + 3.0
"""Least bumper-to-bumper gap between vehicles of one lane (before they surge)."""
EGO_GAP_M = 14.0
"""Least distance from the camera to the centre of a vehicle in its lane, less its half length."""
LONGEST_VEHICLE_M = 12.0
RANDOM_SCENE_FRAMES = 9000
"""``random_scene`` picks a moment in the first ten minutes of its drive."""

_TAG_DRIVE, _TAG_ROAD, _TAG_SIDE, _TAG_TRAFFIC, _TAG_FRAME, _TAG_PICK = 1, 2, 3, 4, 5, 6

FACADES: tuple[Colour, ...] = (
    (228.0, 232.0, 236.0),
    (180.0, 214.0, 236.0),
    (160.0, 200.0, 228.0),
    (190.0, 188.0, 222.0),
    (196.0, 198.0, 200.0),
    (205.0, 175.0, 140.0),
    (120.0, 150.0, 185.0),
    (150.0, 170.0, 200.0),
)
"""Portuguese street fronts (BGR): white, creams, ochre, pink, grey, azulejo blue, brick."""
CAR_COLOURS: tuple[Colour, ...] = (
    (235.0, 235.0, 235.0),
    (190.0, 192.0, 195.0),
    (140.0, 140.0, 142.0),
    (35.0, 35.0, 38.0),
    (110.0, 50.0, 30.0),
    (40.0, 40.0, 160.0),
    (60.0, 90.0, 60.0),
    (100.0, 160.0, 200.0),
)


def _rng(*key: int) -> np.random.Generator:
    return np.random.default_rng([abs(int(k)) * 2 + (k < 0) for k in key])


@dataclass(frozen=True)
class DriveSpec:
    """What stays the same over one drive."""

    seed: int
    lanes: int
    lane_width_m: float
    oncoming_lanes: int
    """Lanes on the left with oncoming traffic (0 on a one-way road)."""
    ego_lane: int
    speed_mps: float
    lane_speeds_mps: tuple[float, ...]
    hfov_deg: float
    camera_height_m: float
    pitch_deg: float
    line_width_m: tuple[float, ...]
    dash_m: float
    gap_m: float
    shoulder_m: float
    curb_m: float
    sidewalk_m: tuple[float, float]
    asphalt: Colour
    paint: Colour
    paint_wear: float
    curb: Colour
    sidewalk: Colour
    terrain: Colour
    sunny: bool
    sun_azimuth_world_rad: float
    sun_elevation_rad: float
    shadow_strength: float
    exposure: float
    white_balance: Colour
    sky_zenith: Colour
    sky_horizon: Colour
    cloudiness: float
    haze_m: float
    skyline: Colour
    skyline_height_rad: float
    noise_sigma: float
    wander: tuple[float, float, float, float]
    """Lateral wander in the lane: amplitude (m), period (s), phase, and a second amplitude."""
    jitter: tuple[tuple[float, float, float], ...]
    """Smooth pitch/roll noise: (frequency Hz, phase, weight) terms."""
    pole_side: int
    pole_spacing_m: float
    pole_phase_m: float

    @property
    def line_styles(self) -> tuple[str, ...]:
        styles = []
        for k in range(self.lanes + 1):
            edge = k in (0, self.lanes)
            divider = self.oncoming_lanes > 0 and k == self.oncoming_lanes
            styles.append(SOLID if edge or divider else DASHED)
        return tuple(styles)

    def lane_offset_m(self, lane: int) -> float:
        """Offset of lane ``lane``'s centre (0 = leftmost) from the centreline."""
        return (lane + 0.5 - self.lanes / 2.0) * self.lane_width_m

    @property
    def curb_edge_m(self) -> float:
        return self.lanes * self.lane_width_m / 2 + self.shoulder_m + self.curb_m


def _u(rng: np.random.Generator, pair: tuple[float, float]) -> float:
    return float(rng.uniform(pair[0], pair[1]))


def _jitter_colour(rng: np.random.Generator, base: Colour, spread: float) -> Colour:
    level = rng.uniform(1 - spread, 1 + spread)
    tint = rng.uniform(0.97, 1.03, 3)
    return tuple(float(np.clip(c * level * t, 0, 255)) for c, t in zip(base, tint, strict=True))


def drive_spec(seed: int, config: SyntheticConfig = DEFAULT_CONFIG) -> DriveSpec:
    """The constant choices of drive ``seed``."""
    rng = _rng(seed, _TAG_DRIVE)
    lanes = int(rng.integers(config.lanes[0], config.lanes[1] + 1))
    oncoming = lanes // 2 if lanes >= 2 and rng.random() < config.oncoming_probability else 0
    ego_lane = int(rng.integers(oncoming, lanes))
    speed = _u(rng, config.speed_mps)
    lane_speeds = []
    for lane in range(lanes):
        if lane < oncoming:
            lane_speeds.append(-speed * float(rng.uniform(0.7, 1.1)))
        elif lane == ego_lane:
            lane_speeds.append(speed)
        else:
            lane_speeds.append(speed + float(rng.uniform(-4.0, 4.0)))
    widths = tuple(
        float(rng.uniform(0.12, 0.2)) if k in (0, lanes) else float(rng.uniform(0.1, 0.15))
        for k in range(lanes + 1)
    )
    dash = float(rng.uniform(2.0, 4.0))
    sunny = bool(rng.random() < config.shadow_probability)
    grey = float(rng.uniform(68, 118))
    grass = rng.random() < 0.7
    terrain = (60.0, 112.0, 88.0) if grass else (90.0, 125.0, 140.0)
    if sunny:
        zenith = _jitter_colour(rng, (215.0, 150.0, 95.0), 0.08)
        horizon = _jitter_colour(rng, (238.0, 222.0, 205.0), 0.04)
        cloudiness = float(rng.uniform(0.0, 0.5))
    else:
        zenith = _jitter_colour(rng, (195.0, 190.0, 186.0), 0.08)
        horizon = _jitter_colour(rng, (216.0, 214.0, 212.0), 0.04)
        cloudiness = float(rng.uniform(0.4, 0.9))
    wb = rng.uniform(0.95, 1.05, 3)
    wb = wb / wb.mean()
    terms = []
    for _ in range(3):
        terms.append(
            (float(rng.uniform(0.3, 2.5)), float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(0.5, 1)))
        )
    norm = math.sqrt(sum(w * w for _, _, w in terms) / 2)
    terms = [(f, p, w / norm) for f, p, w in terms]
    return DriveSpec(
        seed=seed,
        lanes=lanes,
        lane_width_m=_u(rng, config.lane_width_m),
        oncoming_lanes=oncoming,
        ego_lane=ego_lane,
        speed_mps=speed,
        lane_speeds_mps=tuple(lane_speeds),
        hfov_deg=_u(rng, config.hfov_deg),
        camera_height_m=_u(rng, config.camera_height_m),
        pitch_deg=_u(rng, config.pitch_deg),
        line_width_m=widths,
        dash_m=dash,
        gap_m=float(rng.uniform(1.2 * dash, 3.0 * dash)),
        shoulder_m=float(rng.uniform(0.25, 0.8)),
        curb_m=float(rng.uniform(0.15, 0.3)),
        sidewalk_m=(float(rng.uniform(1.5, 4.0)), float(rng.uniform(1.5, 4.0))),
        asphalt=_jitter_colour(rng, (grey, grey, grey), 0.0),
        paint=_jitter_colour(rng, (228.0, 230.0, 232.0), 0.06),
        paint_wear=float(rng.uniform(0.0, 0.4)),
        curb=_jitter_colour(rng, (178.0, 180.0, 182.0), 0.1),
        sidewalk=_jitter_colour(rng, (168.0, 176.0, 182.0), 0.1),
        terrain=_jitter_colour(rng, terrain, 0.12),
        sunny=sunny,
        sun_azimuth_world_rad=float(rng.uniform(0, 2 * math.pi)),
        sun_elevation_rad=math.radians(float(rng.uniform(15, 65))),
        shadow_strength=float(rng.uniform(0.4, 0.65)) if sunny else 0.0,
        exposure=float(np.clip(rng.normal(1.0, 0.1), *config.exposure)),
        white_balance=tuple(float(w) for w in wb),
        sky_zenith=zenith,
        sky_horizon=horizon,
        cloudiness=cloudiness,
        haze_m=float(rng.uniform(400, 1500)),
        skyline=_jitter_colour(rng, (125.0, 138.0, 120.0), 0.12),
        skyline_height_rad=float(rng.uniform(0.01, 0.05)),
        noise_sigma=config.noise_sigma * float(rng.uniform(0.5, 1.5)),
        wander=(
            float(rng.uniform(0.05, 0.3)),
            float(rng.uniform(4, 12)),
            float(rng.uniform(0, 2 * math.pi)),
            float(rng.uniform(0.0, 0.1)),
        ),
        jitter=tuple(terms),
        pole_side=int(rng.choice([-1, 1])),
        pole_spacing_m=_u(rng, config.poles_spacing_m),
        pole_phase_m=float(rng.uniform(0, 30)),
    )


# -- the road over the drive --------------------------------------------------------------------------


def _knots(spec: DriveSpec, lo: float, hi: float, config: SyntheticConfig) -> tuple[np.ndarray, np.ndarray]:
    """Curvature knots (position, curvature) covering ``[lo, hi]``: one per stretch, straight at the start."""
    seg = config.segment_m
    pos, val = [], []
    for j in range(math.floor(lo / seg) - 1, math.floor(hi / seg) + 2):
        rng = _rng(spec.seed, _TAG_ROAD, j)
        straight = j <= 0 or rng.random() < config.straight_probability
        pos.append((j + float(rng.uniform(0.2, 0.8))) * seg)
        val.append(0.0 if straight else float(rng.uniform(-1, 1)) * config.curvature_max)
    return np.array(pos), np.array(val)


def curvature(spec: DriveSpec, s: np.ndarray, config: SyntheticConfig = DEFAULT_CONFIG) -> np.ndarray:
    """Road curvature (1/m, right turns positive) at drive positions ``s``: clothoids between knots."""
    s = np.asarray(s, np.float64)
    pos, val = _knots(spec, float(s.min()), float(s.max()), config)
    return np.interp(s, pos, val)


def _heading(spec: DriveSpec, s0: float, config: SyntheticConfig) -> float:
    """The road's heading at ``s0``: curvature integrated from the drive's start."""
    if s0 <= 0:
        return 0.0
    grid = np.linspace(0.0, s0, max(2, int(s0) + 1))
    k = curvature(spec, grid, config)
    return float(np.sum((k[1:] + k[:-1]) * np.diff(grid)) / 2)


def _cumtrapz(values: np.ndarray, step: float) -> np.ndarray:
    out = np.zeros_like(values)
    out[1:] = np.cumsum((values[1:] + values[:-1]) * step / 2)
    return out


@dataclass(frozen=True)
class _RoadAhead:
    centre: tuple[float, float, float, float]
    arc: np.ndarray
    forward: np.ndarray
    """Car-frame forward distance of the centreline point at each arc length ``arc``."""

    def to_forward(self, s: float) -> float:
        """Car-frame forward distance of a point ``s`` metres along the road (straight beyond the fit)."""
        if s <= 0:
            return s
        if s >= self.arc[-1]:
            return float(self.forward[-1] + (s - self.arc[-1]))
        return float(np.interp(s, self.arc, self.forward))


def _road_ahead(
    spec: DriveSpec, s0: float, lateral_m: float, yaw: float, config: SyntheticConfig
) -> _RoadAhead:
    """The centreline ahead, as the car sees it, fitted with a cubic."""
    step = 1.0
    arc = np.arange(0.0, FIT_RANGE_M + step, step)
    theta = _cumtrapz(curvature(spec, s0 + arc, config), step)
    x = _cumtrapz(np.sin(theta), step)
    y = _cumtrapz(np.cos(theta), step)
    # the car sits lateral_m right of the centreline, yawed right by yaw
    rel_x, rel_y = x - lateral_m, y
    car_x = rel_x * math.cos(yaw) - rel_y * math.sin(yaw)
    car_y = rel_x * math.sin(yaw) + rel_y * math.cos(yaw)
    weights = 1.0 / (1.0 + car_y / 30.0)
    c3, c2, c1, c0 = np.polyfit(car_y, car_x, 3, w=weights)
    return _RoadAhead((float(c0), float(c1), float(c2), float(c3)), arc, car_y)


# -- roadside and traffic -----------------------------------------------------------------------------


def _stretches(lo: float, hi: float, seg: float) -> range:
    return range(math.floor(lo / seg), math.floor(hi / seg) + 1)


def _roadside(spec: DriveSpec, j: int, config: SyntheticConfig):
    """Buildings, trees and poles of stretch ``j`` (drive positions)."""
    seg = config.segment_m
    rng = _rng(spec.seed, _TAG_SIDE, j)
    start, end = j * seg, (j + 1) * seg
    buildings, trees, poles = [], [], []
    for side in (-1, 1):
        walk = spec.sidewalk_m[0 if side < 0 else 1]
        outer = spec.curb_edge_m + walk
        urban = rng.random() < config.buildings_probability
        if urban:
            setback = outer + float(rng.uniform(0.0, 3.0))
            s = start + float(rng.uniform(0, 8))
            while s < end - 6:
                length = min(float(rng.uniform(8, 30)), end - s)
                floors = int(rng.integers(2, 7))
                buildings.append(
                    Building(
                        side=side,
                        s0_m=s,
                        s1_m=s + length,
                        setback_m=setback + float(rng.uniform(0, 0.6)),
                        height_m=floors * 3.0 + float(rng.uniform(0.3, 1.5)),
                        colour=_jitter_colour(rng, FACADES[int(rng.integers(len(FACADES)))], 0.06),
                        window_colour=_jitter_colour(rng, (75.0, 62.0, 55.0), 0.2),
                        window_spacing_m=float(rng.uniform(2.8, 4.5)),
                    )
                )
                s += length + (0.0 if rng.random() < 0.6 else float(rng.uniform(2, 10)))
        rate = config.trees_per_100m * (0.5 if urban else 1.5) * seg / 100
        for _ in range(int(rng.poisson(rate))):
            if urban:
                offset = spec.curb_edge_m + float(rng.uniform(0.6, min(1.4, walk)))
            else:
                offset = outer + float(rng.uniform(0.5, 8.0))
            crown = float(rng.uniform(1.5, 3.5))
            trees.append(
                Tree(
                    s_m=float(rng.uniform(start, end)),
                    offset_m=side * offset,
                    trunk_m=float(rng.uniform(1.8, 3.5)),
                    crown_m=crown,
                    colour=_jitter_colour(rng, (55.0, 110.0, 75.0), 0.25),
                )
            )
    first = (
        spec.pole_phase_m + math.ceil((start - spec.pole_phase_m) / spec.pole_spacing_m) * spec.pole_spacing_m
    )
    for s in np.arange(first, end, spec.pole_spacing_m):
        poles.append(
            Pole(s_m=float(s), offset_m=spec.pole_side * (spec.curb_edge_m + 0.4), height_m=7.5, arm_m=1.8)
        )
    return buildings, trees, poles


def _vehicle(rng: np.random.Generator, s: float, offset: float, oncoming: bool) -> Vehicle:
    pick = rng.random()
    colour = _jitter_colour(rng, CAR_COLOURS[int(rng.integers(len(CAR_COLOURS)))], 0.08)
    if pick < 0.8:
        return Vehicle(
            s,
            offset,
            float(rng.uniform(3.8, 4.9)),
            float(rng.uniform(1.65, 1.9)),
            float(rng.uniform(1.35, 1.6)),
            colour,
            "car",
            oncoming,
        )
    if pick < 0.92:
        body = _jitter_colour(rng, (225.0, 228.0, 230.0), 0.1)
        return Vehicle(
            s,
            offset,
            float(rng.uniform(6.0, 10.0)),
            2.45,
            float(rng.uniform(2.8, 3.6)),
            body,
            "truck",
            oncoming,
        )
    return Vehicle(s, offset, 12.0, 2.5, 3.1, colour, "bus", oncoming)


def _lane_traffic(spec: DriveSpec, lane: int, j: int, config: SyntheticConfig) -> list[tuple[float, Vehicle]]:
    """Vehicles of stretch ``j`` of a lane's moving frame: (position in that frame, vehicle at s=0)."""
    seg = config.segment_m
    rng = _rng(spec.seed, _TAG_TRAFFIC, lane, j)
    count = int(rng.poisson(config.vehicles_per_100m * seg / 100))
    # a margin at both ends keeps vehicles of neighbouring stretches apart
    margin = TRAFFIC_GAP_M + LONGEST_VEHICLE_M / 2
    placed = sorted(float(p) for p in rng.uniform(j * seg + margin, (j + 1) * seg - margin, count))
    out: list[tuple[float, Vehicle]] = []
    offset = spec.lane_offset_m(lane)
    for p in placed:
        v = _vehicle(rng, 0.0, offset + float(rng.uniform(-0.25, 0.25)), lane < spec.oncoming_lanes)
        if out and p - out[-1][0] < TRAFFIC_GAP_M + (out[-1][1].length_m + v.length_m) / 2:
            continue
        if lane == spec.ego_lane and abs(p) < EGO_GAP_M + v.length_m / 2:
            continue
        out.append((p, v))
    return out


# -- one frame ----------------------------------------------------------------------------------------


def _smooth(spec: DriveSpec, t: float, salt: float) -> float:
    """Unit-deviation smooth noise of time (road bumps), one stream per ``salt``."""
    return sum(
        w * math.sin(2 * math.pi * f * t * (1 + 0.37 * salt) + p + 1.7 * salt) for f, p, w in spec.jitter
    )


def drive_scene(seed: int, index: int, config: SyntheticConfig = DEFAULT_CONFIG) -> SceneParams:
    """Frame ``index`` (at ``config.fps``) of drive ``seed``."""
    if index < 0:
        raise SyntheticError(f"frame index must be >= 0, got {index}")
    spec = drive_spec(seed, config)
    return scene_at(spec, index, config)


def random_scene(seed: int, config: SyntheticConfig = DEFAULT_CONFIG) -> SceneParams:
    """One independent scene for training: a random moment of drive ``seed``."""
    index = int(_rng(seed, _TAG_PICK).integers(0, RANDOM_SCENE_FRAMES))
    return drive_scene(seed, index, config)


def scene_at(spec: DriveSpec, index: int, config: SyntheticConfig = DEFAULT_CONFIG) -> SceneParams:
    """Frame ``index`` of the drive ``spec``."""
    t = index / config.fps
    s0 = spec.speed_mps * t
    frame_rng = _rng(spec.seed, _TAG_FRAME, index)
    amp, period, phase, amp2 = spec.wander
    wander = amp * math.sin(2 * math.pi * t / period + phase) + amp2 * math.sin(
        2 * math.pi * t / 2.3 + 2 * phase
    )
    wander_rate = amp * 2 * math.pi / period * math.cos(2 * math.pi * t / period + phase)
    yaw = math.atan2(wander_rate, spec.speed_mps)
    lateral = spec.lane_offset_m(spec.ego_lane) + wander
    ahead = _road_ahead(spec, s0, lateral, yaw, config)

    pitch = math.radians(spec.pitch_deg) + math.radians(config.jitter_pitch_deg) * (
        0.8 * _smooth(spec, t, 0.0) + 0.4 * float(frame_rng.standard_normal())
    )
    roll = math.radians(config.jitter_roll_deg) * (
        0.8 * _smooth(spec, t, 1.0) + 0.4 * float(frame_rng.standard_normal())
    )
    bounce = 0.01 * _smooth(spec, t, 2.0)
    camera = Camera(
        hfov_rad=math.radians(spec.hfov_deg),
        vfov_rad=config.vfov_rad(spec.hfov_deg),
        height_m=spec.camera_height_m + bounce,
        pitch_rad=pitch,
        roll_rad=roll,
    )
    road = Road(
        centre=ahead.centre,
        lanes=spec.lanes,
        lane_width_m=spec.lane_width_m,
        line_styles=spec.line_styles,
        line_width_m=spec.line_width_m,
        dash_m=spec.dash_m,
        gap_m=spec.gap_m,
        odometer_m=s0,
        fit_range_m=FIT_RANGE_M,
        shoulder_m=spec.shoulder_m,
        curb_m=spec.curb_m,
        sidewalk_m=spec.sidewalk_m,
        asphalt=spec.asphalt,
        paint=spec.paint,
        paint_wear=spec.paint_wear,
        curb=spec.curb,
        sidewalk=spec.sidewalk,
        terrain=spec.terrain,
        texture_seed=spec.seed,
    )
    heading = _heading(spec, s0, config) + yaw
    exposure = spec.exposure * (
        1 + 0.06 * _smooth(spec, t / 9.0, 3.0) + 0.01 * float(frame_rng.standard_normal())
    )
    light = Light(
        exposure=float(np.clip(exposure, *config.exposure)),
        white_balance=spec.white_balance,
        sun_azimuth_rad=spec.sun_azimuth_world_rad - heading,
        sun_elevation_rad=spec.sun_elevation_rad,
        shadow_strength=spec.shadow_strength,
        sky_zenith=spec.sky_zenith,
        sky_horizon=spec.sky_horizon,
        cloudiness=spec.cloudiness,
        haze_m=spec.haze_m,
        skyline=spec.skyline,
        skyline_height_rad=spec.skyline_height_rad,
        heading_rad=heading,
        noise_sigma=spec.noise_sigma,
        blur_sigma_px_720=config.blur_sigma_px_720,
        seed=spec.seed,
        noise_seed=int(frame_rng.integers(0, 2**31)),
    )
    buildings, trees, poles = [], [], []
    lo, hi = s0 - VIEW_BEHIND_M, s0 + VIEW_AHEAD_M
    for j in _stretches(lo, hi, config.segment_m):
        b, tr, po = _roadside(spec, j, config)
        for item in b:
            if item.s1_m > lo and item.s0_m < hi:
                buildings.append(
                    Building(
                        **{
                            **_fields(item),
                            "s0_m": ahead.to_forward(item.s0_m - s0),
                            "s1_m": ahead.to_forward(item.s1_m - s0),
                        }
                    )
                )
        trees += [Tree(**{**_fields(x), "s_m": ahead.to_forward(x.s_m - s0)}) for x in tr if lo < x.s_m < hi]
        poles += [Pole(**{**_fields(x), "s_m": ahead.to_forward(x.s_m - s0)}) for x in po if lo < x.s_m < hi]
    vehicles = []
    for lane, speed in enumerate(spec.lane_speeds_mps):
        frame_lo, frame_hi = lo - speed * t, hi - speed * t
        for j in _stretches(frame_lo - 15, frame_hi + 15, config.segment_m):
            for p, v in _lane_traffic(spec, lane, j, config):
                s = p + speed * t - s0
                if lane == spec.ego_lane:  # traffic ahead keeps roughly the car's speed
                    s += EGO_LANE_SURGE_M * math.sin(2 * math.pi * t / (15 + abs(p) % 10) + p)
                if -VIEW_BEHIND_M < s < VIEW_AHEAD_M:
                    vehicles.append(Vehicle(**{**_fields(v), "s_m": ahead.to_forward(s)}))
    return SceneParams(camera, road, light, tuple(vehicles), tuple(buildings), tuple(trees), tuple(poles))


def _fields(item) -> dict:
    return {name: getattr(item, name) for name in item.__dataclass_fields__}
