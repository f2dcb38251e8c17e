"""The synthetic renderer: its truth agrees with its pixels and with the camera geometry, exactly."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from synthetic import (
    ABSENT,
    Camera,
    Light,
    Road,
    SceneParams,
    SyntheticError,
    Vehicle,
    classes,
    h_samples_for,
    random_scene,
    render_frame,
)
from synthetic.road import at_offset
from synthetic.scene import DASHED, SOLID

KNOWN_IDS = {
    classes.ROAD,
    classes.SIDEWALK,
    classes.BUILDING,
    classes.POLE,
    classes.VEGETATION,
    classes.TERRAIN,
    classes.SKY,
    classes.CAR,
    classes.TRUCK,
    classes.BUS,
}
SMALL = (320, 180)


def straight_scene(lanes: int = 3, pitch_deg: float = 2.0, offset_m: float = 0.0, **light) -> SceneParams:
    """A straight, level road ahead of a camera ``offset_m`` right of its centreline, nothing standing."""
    hfov = math.radians(62.0)
    camera = Camera(hfov, 2 * math.atan(math.tan(hfov / 2) * 9 / 16), 1.6, math.radians(pitch_deg))
    styles = tuple(SOLID if k in (0, lanes) else DASHED for k in range(lanes + 1))
    road = Road(
        centre=(-offset_m, 0.0, 0.0, 0.0),
        lanes=lanes,
        lane_width_m=3.5,
        line_styles=styles,
        line_width_m=(0.15,) * (lanes + 1),
        dash_m=3.0,
        gap_m=6.0,
        odometer_m=1234.5,
    )
    defaults = {"shadow_strength": 0.0, "noise_sigma": 0.0, "cloudiness": 0.0}
    return SceneParams(camera, road, Light(**{**defaults, **light}))


@pytest.fixture(scope="module")
def scenes():
    """A few random scenes (urban and rural, sunny and overcast, 2-4 lanes) rendered at 640x360."""
    return [render_frame(random_scene(seed), (640, 360)) for seed in (0, 3, 5, 6)]


def test_outputs_have_the_documented_shapes_and_types():
    frame = render_frame(random_scene(1), SMALL)
    w, h = SMALL
    assert frame.bgr.shape == (h, w, 3) and frame.bgr.dtype == np.uint8
    assert frame.road_mask.shape == (h, w) and frame.road_mask.dtype == bool
    assert frame.lane_instances.dtype == np.uint8 and frame.class_map.dtype == np.uint8
    assert set(np.unique(frame.class_map)) <= KNOWN_IDS  # every pixel has a class, none left 255
    assert np.array_equal(frame.road_mask, frame.class_map == classes.ROAD)
    assert frame.lanes.dtype == np.int32 and frame.lanes.shape[1:] == (len(frame.h_samples),)
    assert np.array_equal(frame.h_samples, h_samples_for(h))
    ids = set(np.unique(frame.lane_instances)) - {0}
    assert ids == set(range(1, len(frame.lanes) + 1))  # one instance per polyline, numbered 1..n
    label = frame.tusimple_label("000001")
    assert label["h_samples"] == [int(r) for r in frame.h_samples] and len(label["lanes"]) == len(frame.lanes)


def test_tusimple_rows_are_tusimples_own_at_720():
    assert list(h_samples_for(720)) == list(range(160, 720, 10))
    assert h_samples_for(256)[0] == round(160 * 256 / 720) and h_samples_for(256)[-1] == round(
        710 * 256 / 720
    )


def test_rendering_is_deterministic_and_seeds_differ():
    params = random_scene(11)
    a, b = render_frame(params, SMALL), render_frame(params, SMALL)
    for field in ("bgr", "class_map", "lane_instances", "markings", "lanes"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert random_scene(11) == params  # parameters too are a pure function of the seed
    other = render_frame(random_scene(12), SMALL)
    assert np.abs(a.bgr.astype(int) - other.bgr.astype(int)).mean() > 10


def test_road_pixels_are_asphalt_and_paint_is_bright(scenes):
    for frame in scenes:
        gray = cv2.cvtColor(frame.bgr, cv2.COLOR_BGR2GRAY).astype(float)
        sat = frame.bgr.max(axis=2).astype(int) - frame.bgr.min(axis=2).astype(int)
        near = np.zeros_like(frame.road_mask)
        near[frame.bgr.shape[0] * 11 // 20 :] = True  # close to the car: little haze, big pixels
        road = (
            frame.road_mask
            & ~cv2.dilate(frame.markings.astype(np.uint8), np.ones((5, 5))).astype(bool)
            & near
        )
        paint = frame.markings & near
        assert road.sum() > 1000 and paint.sum() > 50
        assert np.median(sat[road]) < 25  # asphalt is grey
        # paint stands out from the asphalt (both darker in shadow, so as a ratio)
        assert np.median(gray[paint]) > 1.4 * np.median(gray[road]) and np.median(gray[paint]) > 90
        sky = frame.class_map == classes.SKY
        assert np.median(frame.bgr[sky][:, 0]) >= np.median(frame.bgr[sky][:, 2])  # sky: bluish or grey
    overcast = render_frame(straight_scene(lanes=2, offset_m=1.75, cloudiness=0.5), (640, 360))
    gray = cv2.cvtColor(overcast.bgr, cv2.COLOR_BGR2GRAY).astype(float)
    road, sidewalk = overcast.road_mask & ~overcast.markings, overcast.class_map == classes.SIDEWALK
    assert sidewalk.sum() > 500
    assert np.median(gray[sidewalk]) > np.median(gray[road]) + 40  # stone is lighter than asphalt


def test_markings_are_on_the_road_and_solid_lines_are_painted_near_the_car():
    scene = straight_scene(lanes=2, offset_m=1.75)  # in the right lane: its edge line is near
    frame = render_frame(scene, (1280, 720))
    assert not (frame.markings & ~frame.road_mask).any()
    gray = cv2.cvtColor(frame.bgr, cv2.COLOR_BGR2GRAY)
    edge = frame.lane_instances == len(frame.lanes)  # the right edge line: solid
    low = np.zeros_like(edge)
    low[540:] = True
    assert (edge & low).sum() > 200
    assert (frame.markings[edge & low]).mean() > 0.95
    assert np.median(gray[edge & low]) > 170


def test_dashes_cover_their_share_of_a_dashed_line():
    scene = straight_scene(pitch_deg=3.0)
    size = (1280, 720)
    frame = render_frame(scene, size)
    s = np.arange(6.0, 30.0, 0.02)
    from synthetic.camera import make_view

    view = make_view(scene.camera, size)
    for k, expected in ((1, 3.0 / 9.0), (0, 1.0)):
        ground = at_offset(scene.road, s, scene.road.line_offset_m(k))
        uv, _ = view.project(np.concatenate([ground, np.zeros((len(s), 1))], axis=1))
        u, v = np.round(uv).astype(int).T
        inside = (u >= 0) & (u < size[0]) & (v >= 0) & (v < size[1])
        painted = frame.markings[v[inside], u[inside]]
        assert painted.mean() == pytest.approx(expected, abs=0.06)


def test_lane_lines_are_numbered_left_to_right(scenes):
    for frame in scenes:
        for row in range(frame.lane_instances.shape[0]):
            ids = frame.lane_instances[row][frame.lane_instances[row] > 0]
            if len(ids):
                assert np.all(np.diff(ids.astype(int)) >= 0), row  # ids never decrease going right
        for a, b in zip(frame.lanes[:-1], frame.lanes[1:], strict=True):
            both = (a != ABSENT) & (b != ABSENT)
            assert np.all(a[both] < b[both])


def test_tusimple_points_lie_on_their_instance(scenes):
    for frame in scenes:
        checked = 0
        for k, lane in enumerate(frame.lanes):
            for row, x in zip(frame.h_samples, lane, strict=True):
                if x == ABSENT:
                    continue
                window = frame.lane_instances[row, max(0, x - 2) : x + 3]
                assert (k + 1) in window, (k, row, x)
                checked += 1
        assert checked > 20


def test_lines_converge_at_the_vanishing_point_of_the_camera():
    """On a straight road the lines are image lines meeting at (cx, cy - fy tan pitch)."""
    pitch = 2.5
    frame = render_frame(straight_scene(lanes=4, pitch_deg=pitch), (1280, 720))
    k = frame.camera_matrix
    vanish = np.array([k[0, 2], k[1, 2] - k[1, 1] * math.tan(math.radians(pitch))])
    fits = []
    for lane in frame.lanes:
        valid = lane != ABSENT
        assert valid.sum() >= 10
        fits.append(np.polyfit(frame.h_samples[valid], lane[valid], 1))  # x = a y + b
    for (a1, b1), (a2, b2) in itertools.pairwise(fits):
        y = (b2 - b1) / (a1 - a2)
        assert y == pytest.approx(vanish[1], abs=2.0)
        assert a1 * y + b1 == pytest.approx(vanish[0], abs=2.0)
    full = np.nonzero(np.all(frame.lanes != ABSENT, axis=0))[0]
    near, far = np.diff(frame.lanes[:, full[-1]]), np.diff(frame.lanes[:, full[0]])
    assert full[-1] - full[0] > 10 and np.all(near > far)  # lines draw together towards the horizon


def test_lane_spacing_in_pixels_matches_the_metric_geometry():
    """Level camera: a ground row at depth Z = fy h / (v - cy) has lines fx * 3.5 / Z apart."""
    frame = render_frame(straight_scene(lanes=3, pitch_deg=0.0), (1280, 720))
    k = frame.camera_matrix
    full = np.nonzero(np.all(frame.lanes != ABSENT, axis=0))[0]
    assert len(frame.lanes) == 4 and len(full) > 10
    for i in (full[0], full[len(full) // 2], full[-1]):
        v = frame.h_samples[i]
        depth = k[1, 1] * 1.6 / (v - k[1, 2])
        xs = frame.lanes[:, i]
        assert np.diff(xs) == pytest.approx(k[0, 0] * 3.5 / depth, abs=1.5)


def test_a_vehicle_removes_the_road_and_lane_truth_it_covers():
    base = straight_scene(lanes=2)
    car = Vehicle(s_m=14.0, offset_m=0.0, colour=(40.0, 40.0, 160.0))  # straddles the middle line
    with_car = render_frame(replace(base, vehicles=(car,)), (640, 360))
    without = render_frame(base, (640, 360))
    body = with_car.class_map == classes.CAR
    assert body.sum() > 500
    assert not (with_car.road_mask & body).any() and not (with_car.lane_instances[body] > 0).any()
    assert not with_car.markings[body].any()
    assert without.road_mask[body].mean() > 0.5 and (without.lane_instances[body] == 2).any()
    middle = 1  # lines: left edge, middle, right edge
    hidden = (without.lanes[middle] != ABSENT) & (with_car.lanes[middle] == ABSENT)
    rows = with_car.h_samples[hidden]
    assert len(rows) >= 2
    assert all(body[r, without.lanes[middle][i]] for r, i in zip(rows, np.nonzero(hidden)[0], strict=True))
    visible = with_car.lanes[middle] != ABSENT
    assert np.array_equal(with_car.lanes[middle][visible], without.lanes[middle][visible])
    car_colour = with_car.bgr[body].mean(axis=0)
    assert car_colour[2] > car_colour[0] + 30  # the red car is red where its class says


def test_sizes_show_the_same_scene():
    params = random_scene(5)
    big = render_frame(params, (1024, 512))
    small = render_frame(params, (512, 256))
    down = cv2.resize(big.class_map, (512, 256), interpolation=cv2.INTER_NEAREST)
    assert (down == small.class_map).mean() > 0.95
    road_big = cv2.resize(big.road_mask.astype(np.uint8), (512, 256), interpolation=cv2.INTER_AREA)
    inter = (road_big.astype(bool) & small.road_mask).sum()
    union = (road_big.astype(bool) | small.road_mask).sum()
    assert inter / union > 0.95
    assert len(big.lanes) == len(small.lanes)


def test_bad_sizes_are_told_in_one_sentence():
    for size in ((8, 8), ("a", 3), (100,)):
        with pytest.raises(SyntheticError) as err:
            render_frame(random_scene(0), size)
        assert "\n" not in str(err.value) and "size" in str(err.value)
