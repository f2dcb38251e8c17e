"""Synthetic drives: frames follow one another like driving, and frame i is the same however it is reached."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from synthetic import (
    DEFAULT_CONFIG,
    SyntheticError,
    drive_scene,
    drive_spec,
    random_scene,
    render_frame,
)
from synthetic.camera import make_view
from synthetic.layout import curvature, scene_at
from synthetic.road import at_offset
from synthetic.scene import DASHED

SEED = 4


def test_a_frame_is_the_same_however_it_is_reached():
    spec = drive_spec(SEED)
    late = drive_scene(SEED, 90)
    assert scene_at(spec, 90) == late
    for i in (0, 3, 89):
        drive_scene(SEED, i)  # rendering other frames first changes nothing
    assert drive_scene(SEED, 90) == late
    a = render_frame(late, (160, 96))
    b = render_frame(drive_scene(SEED, 90), (160, 96))
    assert np.array_equal(a.bgr, b.bgr) and np.array_equal(a.lane_instances, b.lane_instances)
    with pytest.raises(SyntheticError):
        drive_scene(SEED, -1)


def test_the_car_moves_at_its_speed_and_the_world_comes_towards_it():
    spec = drive_spec(SEED)
    a, b = drive_scene(SEED, 30), drive_scene(SEED, 31)
    step = spec.speed_mps / DEFAULT_CONFIG.fps
    assert b.road.odometer_m - a.road.odometer_m == pytest.approx(step)
    # roadside things stand still in the world: each comes one step closer (a little less on a bend)
    pairs = [(ta.s_m, tb.s_m) for ta in a.trees for tb in b.trees if ta.offset_m == tb.offset_m]
    assert len(pairs) > 3
    assert all(sa - sb == pytest.approx(step, rel=0.1) for sa, sb in pairs)


def _dash_profile(params, s: np.ndarray, line: int, size=(1280, 720)) -> np.ndarray:
    """Whether each ground point along a lane line is painted in the rendered frame."""
    frame = render_frame(params, size)
    view = make_view(params.camera, size)
    ground = at_offset(params.road, s, params.road.line_offset_m(line))
    uv, _ = view.project(np.concatenate([ground, np.zeros((len(s), 1))], axis=1))
    u, v = np.round(uv).astype(int).T
    inside = (u >= 0) & (u < size[0]) & (v >= 0) & (v < size[1])
    out = np.full(len(s), np.nan)
    out[inside] = frame.markings[v[inside], u[inside]]
    return out


def test_dashes_move_towards_the_car_by_the_distance_driven():
    spec = drive_spec(SEED)
    line = next(k for k, style in enumerate(spec.line_styles) if style == DASHED)
    a, b = drive_scene(SEED, 40), drive_scene(SEED, 41)
    # no vehicles, so that nothing covers the paint being compared
    a, b = replace(a, vehicles=()), replace(b, vehicles=())
    s = np.arange(8.0, 30.0, 0.02)
    pa, pb = _dash_profile(a, s, line), _dash_profile(b, s, line)
    step = b.road.odometer_m - a.road.odometer_m
    shifts = np.arange(-1.5, 1.5, 0.02)
    score = []
    for shift in shifts:
        moved = np.interp(s + shift, s, pa, left=np.nan, right=np.nan)
        both = ~np.isnan(moved) & ~np.isnan(pb)
        score.append(np.mean(moved[both] == pb[both]))
    best = shifts[int(np.argmax(score))]
    assert max(score) > 0.95
    assert best == pytest.approx(step, abs=0.1)  # what was at s + step is now at s


def test_the_road_bends_and_the_camera_shakes_over_a_drive():
    spec = drive_spec(SEED)
    k = curvature(spec, np.arange(0.0, 3000.0, 5.0))
    assert np.abs(k).max() > 0.2 * DEFAULT_CONFIG.curvature_max and np.ptp(k) > 0  # bends come and go
    assert np.abs(k).max() <= DEFAULT_CONFIG.curvature_max
    # clothoids: curvature changes linearly between knots at least 40 m apart, never jumps
    assert np.abs(np.diff(k) / 5.0).max() <= 2 * DEFAULT_CONFIG.curvature_max / 40.0 + 1e-12
    scenes = [drive_scene(SEED, i) for i in range(0, 300, 3)]
    pitch = np.degrees([p.camera.pitch_rad for p in scenes])
    roll = np.degrees([p.camera.roll_rad for p in scenes])
    assert pitch.std() == pytest.approx(DEFAULT_CONFIG.jitter_pitch_deg, rel=0.6)
    assert roll.std() == pytest.approx(DEFAULT_CONFIG.jitter_roll_deg, rel=0.6)
    assert abs(pitch.mean() - spec.pitch_deg) < 0.3
    exposure = [p.light.exposure for p in scenes]
    assert np.ptp(exposure) > 0.01  # the light changes over the drive


def test_drives_vary_within_the_configured_ranges():
    specs = [drive_spec(seed) for seed in range(60)]
    assert {s.lanes for s in specs} == {2, 3, 4}
    assert {s.sunny for s in specs} == {True, False}
    assert any(s.oncoming_lanes for s in specs) and any(not s.oncoming_lanes for s in specs)
    for s in specs:
        assert s.oncoming_lanes <= s.ego_lane < s.lanes  # the car drives in a lane of its own direction
        assert DEFAULT_CONFIG.lane_width_m[0] <= s.lane_width_m <= DEFAULT_CONFIG.lane_width_m[1]
        styles = s.line_styles
        assert styles[0] == styles[-1] == "solid" and len(styles) == s.lanes + 1
    scenes = [random_scene(seed) for seed in range(20)]
    assert sum(len(p.vehicles) > 0 for p in scenes) > 10 and sum(len(p.buildings) > 0 for p in scenes) > 5


def test_traffic_never_drives_through_the_camera():
    for seed in range(6):
        spec = drive_spec(seed)
        for i in range(0, 600, 20):
            params = drive_scene(seed, i)
            for v in params.vehicles:
                ego_lane_centre = spec.lane_offset_m(spec.ego_lane)
                if abs(v.offset_m - ego_lane_centre) < 0.5:
                    assert abs(v.s_m) > v.length_m / 2 + 5, (seed, i, v)


def test_the_sensor_aspect_sets_the_vertical_field_of_view():
    p = drive_scene(1, 0)
    ratio = math.tan(p.camera.hfov_rad / 2) / math.tan(p.camera.vfov_rad / 2)
    assert ratio == pytest.approx(DEFAULT_CONFIG.aspect)


def test_vehicles_of_one_lane_never_overlap():
    for seed in range(8):
        spec = drive_spec(seed)
        centres = np.array([spec.lane_offset_m(lane) for lane in range(spec.lanes)])
        for i in range(0, 900, 30):
            params = drive_scene(seed, i)
            by_lane: dict[int, list] = {}
            for v in params.vehicles:
                by_lane.setdefault(int(np.argmin(np.abs(centres - v.offset_m))), []).append(v)
            for vehicles in by_lane.values():
                vehicles.sort(key=lambda v: v.s_m)
                for a, b in itertools.pairwise(vehicles):
                    assert b.s_m - a.s_m > (a.length_m + b.length_m) / 2, (seed, i)
