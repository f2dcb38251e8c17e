"""Lane instances -> TuSimple lanes: geometry of the scaling, extent, fitting, and selection."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from evaluation.config import EvaluationConfig
from evaluation.errors import EvaluationError
from evaluation.lanes_to_tusimple import (
    NO_POINT,
    LanePixels,
    fit_lane,
    instances_to_lanes,
    lane_pixels,
)
from evaluation.tusimple import bench

H_SAMPLES = list(range(160, 720, 10))
FRAME = (1280, 720)
SX, SY = 1280 / 512, 720 / 256


def _map_to_frame_x(col: float) -> float:
    return (col + 0.5) * SX - 0.5


def _map_to_frame_y(row: float) -> float:
    return (row + 0.5) * SY - 0.5


def _straight_instance(rows=range(100, 201), x0: float = 100.0, slope: float = 0.5, k: int = 1):
    inst = np.zeros((256, 512), dtype=np.uint8)
    for r in rows:
        inst[r, round(x0 + slope * r)] = k
    return inst


def test_a_straight_line_is_sampled_where_it_is_and_minus_two_elsewhere() -> None:
    inst = _straight_instance()
    (lane,) = instances_to_lanes(inst, FRAME, H_SAMPLES)
    top, bottom = _map_to_frame_y(100) - SY / 2, _map_to_frame_y(200) + SY / 2
    for y, x in zip(H_SAMPLES, lane, strict=True):
        if top <= y <= bottom:
            row = (y + 0.5) / SY - 0.5  # the map row at this frame row
            assert x == pytest.approx(_map_to_frame_x(100 + 0.5 * row), abs=2.0), y
        else:
            assert x == NO_POINT, y
    assert lane.count(NO_POINT) == len(H_SAMPLES) - sum(top <= y <= bottom for y in H_SAMPLES)


def test_a_curved_line_is_fitted_with_the_polynomial() -> None:
    inst = np.zeros((256, 512), dtype=np.uint8)
    rows = np.arange(60, 250)
    cols = 50 + 0.004 * (rows - 60) ** 2
    inst[rows, np.round(cols).astype(int)] = 3
    (lane,) = instances_to_lanes(inst, FRAME, H_SAMPLES)
    (line,) = instances_to_lanes(inst, FRAME, H_SAMPLES, EvaluationConfig(fit_degree=1))
    truth = []
    for y in H_SAMPLES:
        row = (y + 0.5) / SY - 0.5
        truth.append(_map_to_frame_x(50 + 0.004 * (row - 60) ** 2) if 60 <= row <= 249 else NO_POINT)
    valid = [i for i, t in enumerate(truth) if t != NO_POINT]
    err2 = max(abs(lane[i] - truth[i]) for i in valid)
    err1 = max(abs(line[i] - truth[i]) for i in valid)
    assert err2 <= 2.0 < err1  # a straight fit cannot follow the curve; the quadratic does


def test_points_outside_the_frame_are_minus_two() -> None:
    ys = np.arange(300.0, 701.0, 2.0)
    pixels = LanePixels(1, xs=2.0 * ys - 700.0, ys=ys)  # x < 0 above y = 350, x > 1279 nowhere
    lane = fit_lane(pixels, H_SAMPLES, FRAME, row_height=SY, degree=1)
    for y, x in zip(H_SAMPLES, lane, strict=True):
        expected = 2 * y - 700
        assert x == (expected if 300 - SY / 2 <= y <= 700 + SY / 2 and expected >= 0 else NO_POINT), y
    wide = LanePixels(1, xs=4.0 * ys - 1500.0, ys=ys)  # x > 1279 below y = 695
    assert fit_lane(wide, [690, 700], FRAME, row_height=SY, degree=1) == [1260, NO_POINT]


def test_small_clusters_dropped_largest_kept_left_to_right() -> None:
    inst = np.zeros((256, 512), dtype=np.uint8)
    for k, (x0, length) in enumerate([(400, 150), (100, 120), (250, 140), (40, 60), (480, 10)], start=1):
        inst[250 - length : 250, x0] = k  # vertical lines of different lengths
    config = EvaluationConfig(max_lanes=3, min_lane_pixels=15)
    kept = lane_pixels(inst, FRAME, config)
    assert [p.instance_id for p in kept] == [1, 3, 2]  # the 3 largest; the 10-pixel one is noise anyway
    lanes = instances_to_lanes(inst, FRAME, H_SAMPLES, config)
    firsts = [next(x for x in lane if x != NO_POINT) for lane in lanes]
    assert firsts == sorted(firsts) and len(lanes) == 3
    assert len(instances_to_lanes(inst, FRAME, H_SAMPLES, EvaluationConfig(max_lanes=None))) == 4


def test_empty_map_gives_no_lanes_and_bad_maps_raise() -> None:
    assert instances_to_lanes(np.zeros((256, 512), np.uint8), FRAME, H_SAMPLES) == []
    with pytest.raises(EvaluationError, match="2-D integer"):
        instances_to_lanes(np.zeros((4, 256, 512), np.uint8), FRAME, H_SAMPLES)
    with pytest.raises(EvaluationError, match="2-D integer"):
        instances_to_lanes(np.zeros((256, 512), np.float32), FRAME, H_SAMPLES)


def test_label_lanes_drawn_as_an_instance_map_come_back_and_score_full(shared) -> None:
    """The real label of the shared clip, rasterised at LaneNet's size: the round trip must score ~1."""
    label = json.loads((shared / "frames/tusimple/clip_0601_1494452927854312215/label.json").read_text())
    ys = np.array(label["h_samples"], dtype=np.float64)
    inst = np.zeros((256, 512), dtype=np.uint8)
    for k, lane in enumerate(label["lanes"], start=1):
        xs = np.array(lane, dtype=np.float64)
        ok = xs >= 0
        pts = np.stack([(xs[ok] + 0.5) / SX - 0.5, (ys[ok] + 0.5) / SY - 0.5], axis=1)
        cv2.polylines(inst, [np.round(pts * 16).astype(np.int32)], False, k, 2, cv2.LINE_8, shift=4)
    lanes = instances_to_lanes(inst, FRAME, label["h_samples"], EvaluationConfig(max_lanes=None))
    assert len(lanes) == len(label["lanes"]) == 5
    score = bench(lanes, label["lanes"], label["h_samples"], 0.0)
    assert score.accuracy >= 0.95 and score.fp == 0.0 and score.fn == 0.0
