"""Checks against the original implementations' outputs on two real frames (../shared/models/expected)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from sklearn.metrics import adjusted_rand_score

from inference.config import InferenceConfig
from inference.runner import NetworkOutputs, NetworkRunner

FRAMES = {
    "aveiro_street": "frames/aveiro/aveiro_street.jpg",
    "clip_0601_1494452927854312215_20": "frames/tusimple/clip_0601_1494452927854312215/20.jpg",
}


def _png(shared, name: str, kind: str) -> np.ndarray:
    return cv2.imread(str(shared / "models" / "expected" / f"{name}.{kind}.png"), cv2.IMREAD_UNCHANGED)


@pytest.fixture(scope="module")
def outputs(shared) -> dict[str, NetworkOutputs]:
    config = InferenceConfig(
        enet_weights=shared / "models" / "enet_cityscapes.pth",
        lanenet_weights=shared / "models" / "lanenet_tusimple.pth",
        device="cpu",
        embedding_dtype="float32",
    )
    runner = NetworkRunner(config)
    images = [cv2.imread(str(shared / path)) for path in FRAMES.values()]
    return dict(zip(FRAMES, runner.run(images), strict=True))


@pytest.fixture(scope="module")
def summary(shared) -> dict:
    return json.loads((shared / "models" / "expected" / "summary.json").read_text())


@pytest.mark.parametrize("name", FRAMES)
def test_enet_train_ids(shared, outputs, summary, name: str) -> None:
    expected = _png(shared, name, "enet_1024x512_trainids")
    ours = outputs[name].enet_trainids
    assert ours.shape == expected.shape == (512, 1024)
    assert (ours == expected).mean() >= 0.995
    assert outputs[name].enet_road.mean() == pytest.approx(
        summary[name]["enet_1024x512"]["road_fraction"], abs=5e-3
    )


@pytest.mark.parametrize("name", FRAMES)
def test_lanenet_binary_and_embedding(shared, outputs, name: str) -> None:
    expected = _png(shared, name, "lanenet_512x256_binary")
    assert (outputs[name].lanenet_binary == expected).mean() >= 0.995
    embedding = np.load(shared / "models" / "expected" / f"{name}.lanenet_512x256_embedding_f16.npy")
    diff = np.abs(outputs[name].lanenet_embedding - embedding.astype(np.float32))
    assert diff.max() <= 1e-2, f"max abs embedding difference {diff.max():.2e}"


@pytest.mark.parametrize("name", FRAMES)
def test_lane_instances(shared, outputs, summary, name: str) -> None:
    expected = _png(shared, name, "lanenet_512x256_instances")
    ours = outputs[name].lanenet_instances
    lanes = (expected > 0) | (ours > 0)
    assert lanes.sum() == summary[name]["lanenet_512x256"]["lane_pixels_rows50_cleared"]
    assert adjusted_rand_score(expected[lanes], ours[lanes]) >= 0.99
    assert outputs[name].n_lanes == summary[name]["lanenet_512x256"]["meanshift_clusters"]
