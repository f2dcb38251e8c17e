"""Do networks trained on real roads see the synthetic road? The shared ENet and LaneNet, on three scenes.

A guard that the frames stay plausible, not a quality claim: the bars sit below what was measured when
this was written (these three scenes: ENet road IoU 0.52 on average, LaneNet lane pixels 0.73
precision and 0.76 recall; over ten scenes 0.62, 0.75 and 0.80). ENet, trained on Cityscapes, takes
much of the flatter synthetic surfaces for vehicles; LaneNet, trained on TuSimple, sees the lines well.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from synthetic import random_scene, render_frame

SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def seen(shared):
    from inference import InferenceConfig
    from inference.runner import NetworkRunner

    runner = NetworkRunner(
        InferenceConfig(
            enet_weights=shared / "models/enet_cityscapes.pth",
            lanenet_weights=shared / "models/lanenet_tusimple.pth",
            threads=2,
        )
    )
    frames = [render_frame(random_scene(seed), (1280, 720)) for seed in SEEDS]
    return frames, runner.run([f.bgr for f in frames])


def test_enet_finds_the_synthetic_road(seen):
    frames, outputs = seen
    ious = []
    for frame, out in zip(frames, outputs, strict=True):
        truth = cv2.resize(frame.road_mask.astype(np.uint8), (1024, 512), interpolation=cv2.INTER_NEAREST) > 0
        ious.append((out.enet_road & truth).sum() / (out.enet_road | truth).sum())
    assert np.mean(ious) > 0.35


def test_lanenet_finds_the_synthetic_lane_lines(seen):
    frames, outputs = seen
    precision, recall = [], []
    kernel = np.ones((5, 5), np.uint8)
    for frame, out in zip(frames, outputs, strict=True):
        truth = cv2.resize(frame.lane_instances, (512, 256), interpolation=cv2.INTER_NEAREST) > 0
        found = out.lanenet_binary > 0
        found[:50] = False  # above LaneNet's horizon, as the original implementation does
        precision.append(
            (found & cv2.dilate(truth.astype(np.uint8), kernel).astype(bool)).sum() / found.sum()
        )
        recall.append((truth & cv2.dilate(found.astype(np.uint8), kernel).astype(bool)).sum() / truth.sum())
    assert np.mean(precision) > 0.55 and np.mean(recall) > 0.55
