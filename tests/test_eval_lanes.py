"""Lane instances -> a benchmark's lanes: the evaluators score the batch job's own lanes (issue 38), its
fitted lines sampled at the benchmark's rows inside their extent, the longest kept, left to right."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from evaluation.config import EvaluationConfig
from evaluation.errors import EvaluationError
from evaluation.job_lanes import NO_POINT, instances_to_lanes
from evaluation.tusimple import bench
from postproc import PostprocConfig, lanenet_lanes

H_SAMPLES = list(range(160, 720, 10))
FRAME = (1280, 720)
SX, SY = 1280 / 512, 720 / 256


def _line(inst: np.ndarray, points: list[tuple[float, float]], k: int, thickness: int = 5) -> None:
    """Draw a lane line as LaneNet marks one: a few pixels wide (thinner ones are the job's noise)."""
    pts = np.round(np.array(points) * 16).astype(np.int32)
    cv2.polylines(inst, [pts], False, k, thickness, cv2.LINE_8, shift=4)


def _sampled(fit, ys: list[float]) -> list[int]:
    """A map fit sampled as the job's lane at frame rows ``ys`` (the geometry the module states)."""
    frame_fit = fit.scaled(SX, SY)
    out = []
    for y in ys:
        x = float(frame_fit.x_at(y))
        inside = frame_fit.top - SY / 2 <= y <= frame_fit.bottom + SY / 2 and 0 <= x <= FRAME[0] - 1
        out.append(round(x) if inside else NO_POINT)
    return out


@pytest.mark.parametrize("method", ["robust", "paper"])
def test_the_lanes_scored_are_the_jobs_own_fits(method) -> None:
    inst = np.zeros((256, 512), np.uint8)
    _line(inst, [(120, 250), (230, 90)], 1)
    _line(inst, [(400, 250), (290, 90)], 2)
    _line(inst, [(470, 250), (330, 100)], 3)
    postproc = PostprocConfig(lane_method=method)
    lanes = instances_to_lanes(inst, FRAME, H_SAMPLES, EvaluationConfig(postproc=postproc, keep_lines=None))
    job = lanenet_lanes(inst, postproc)
    assert len(job.fits) == 3
    assert lanes == [_sampled(fit, H_SAMPLES) for fit in job.fits]
    firsts = [next(x for x in reversed(lane) if x != NO_POINT) for lane in lanes]
    assert firsts == sorted(firsts)  # left to right, as the job orders them


def test_a_line_is_sampled_where_it_is_and_minus_two_elsewhere() -> None:
    inst = np.zeros((256, 512), np.uint8)
    _line(inst, [(150, 200), (200, 100)], 1)
    (lane,) = instances_to_lanes(inst, FRAME, H_SAMPLES)
    covered = [y for y, x in zip(H_SAMPLES, lane, strict=True) if x != NO_POINT]
    assert covered and min(covered) >= (100 - 3) * SY and max(covered) <= (200 + 3) * SY
    for y, x in zip(H_SAMPLES, lane, strict=True):
        if x != NO_POINT:
            row = (y + 0.5) / SY - 0.5
            assert x == pytest.approx((150 + (200 - row) * 50 / 100 + 0.5) * SX - 0.5, abs=4.0), y


def test_points_outside_the_frame_are_minus_two() -> None:
    inst = np.zeros((256, 512), np.uint8)
    _line(inst, [(2, 250), (120, 90)], 1)  # leaves the frame through its left side at the bottom
    (lane,) = instances_to_lanes(inst, FRAME, H_SAMPLES)
    assert all(x == NO_POINT or 0 <= x <= FRAME[0] - 1 for x in lane)


def test_the_longest_lines_are_kept_left_to_right() -> None:
    inst = np.zeros((256, 512), np.uint8)
    for k, (x, top) in enumerate([(400, 100), (100, 120), (250, 110), (40, 128)], start=1):
        _line(inst, [(x, 250), (x, top)], k, thickness=6)  # vertical lines of different lengths
    lanes = instances_to_lanes(inst, FRAME, H_SAMPLES, EvaluationConfig(keep_lines=3))
    bottoms = [lane[-1] for lane in lanes]
    assert bottoms == sorted(bottoms) and len(lanes) == 3
    assert [round((b + 0.5) / SX - 0.5) for b in bottoms] == [100, 250, 400]  # not the shortest, at 40
    assert len(instances_to_lanes(inst, FRAME, H_SAMPLES, EvaluationConfig(keep_lines=None))) == 4


def test_empty_map_gives_no_lanes_and_bad_maps_raise() -> None:
    assert instances_to_lanes(np.zeros((256, 512), np.uint8), FRAME, H_SAMPLES) == []
    with pytest.raises(EvaluationError, match="cannot be post-processed"):
        instances_to_lanes(np.zeros((4, 256, 512), np.uint8), FRAME, H_SAMPLES)
    with pytest.raises(EvaluationError, match="cannot be post-processed"):
        instances_to_lanes(np.zeros((256, 512), np.float32), FRAME, H_SAMPLES)


def test_label_lanes_drawn_as_an_instance_map_come_back_and_score_full(shared) -> None:
    """The real label of the shared clip, rasterised at LaneNet's size: the round trip must score ~1."""
    label = json.loads((shared / "frames/tusimple/clip_0601_1494452927854312215/label.json").read_text())
    ys = np.array(label["h_samples"], dtype=np.float64)
    inst = np.zeros((256, 512), dtype=np.uint8)
    for k, lane in enumerate(label["lanes"], start=1):
        xs = np.array(lane, dtype=np.float64)
        ok = xs >= 0
        _line(inst, list(zip((xs[ok] + 0.5) / SX - 0.5, (ys[ok] + 0.5) / SY - 0.5, strict=True)), k)
    lanes = instances_to_lanes(inst, FRAME, label["h_samples"], EvaluationConfig(keep_lines=None))
    assert len(lanes) == len(label["lanes"]) == 5
    score = bench(lanes, label["lanes"], label["h_samples"], 0.0)
    assert score.accuracy >= 0.95 and score.fp == 0.0 and score.fn == 0.0
