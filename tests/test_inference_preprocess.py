"""Pre-processing: the checkpoints' recipes, vectorised per batch; odd sizes resized, bad images refused."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from inference.errors import ImageError
from inference.preprocess import (
    ENET_CITYSCAPES_PREPROCESSING,
    LANENET_TUSIMPLE_PREPROCESSING,
    preprocess,
    resize_batch,
)

AVEIRO = "frames/aveiro/aveiro_street.jpg"
TUSIMPLE = "frames/tusimple/clip_0601_1494452927854312215/20.jpg"


@pytest.fixture(scope="module")
def frames(shared) -> list[np.ndarray]:
    return [cv2.imread(str(shared / AVEIRO)), cv2.imread(str(shared / TUSIMPLE))]


def test_enet_recipe_matches_the_reference_formula(frames: list[np.ndarray]) -> None:
    x = preprocess(frames, ENET_CITYSCAPES_PREPROCESSING)
    assert x.shape == (2, 3, 512, 1024) and x.dtype == torch.float32
    mean, std = np.array([0.485, 0.456, 0.406]), np.array([0.229, 0.224, 0.225])
    for i, frame in enumerate(frames):
        rgb = cv2.cvtColor(cv2.resize(frame, (1024, 512), interpolation=cv2.INTER_LINEAR), cv2.COLOR_BGR2RGB)
        ref = ((rgb / 255.0 - mean) / std).transpose(2, 0, 1)
        np.testing.assert_allclose(x[i].numpy(), ref, atol=1e-5)


def test_lanenet_recipe_keeps_bgr(frames: list[np.ndarray]) -> None:
    x = preprocess(frames, LANENET_TUSIMPLE_PREPROCESSING)
    assert x.shape == (2, 3, 256, 512)
    ref = cv2.resize(frames[1], (512, 256), interpolation=cv2.INTER_LINEAR) / 127.5 - 1.0
    np.testing.assert_allclose(x[1].numpy(), ref.transpose(2, 0, 1), atol=1e-5)


@pytest.mark.parametrize("shape", [(5, 7, 3), (255, 511, 3), (1, 1, 3), (2000, 3001, 3)])
def test_small_and_odd_sizes_are_resized_not_cropped(shape: tuple[int, int, int]) -> None:
    image = np.zeros(shape, dtype=np.uint8)
    image[:, shape[1] // 2 :] = 255  # right half white; a crop would change the proportion
    out = resize_batch([image], (512, 256))
    assert out.shape == (1, 256, 512, 3)
    np.testing.assert_array_equal(out[0], cv2.resize(image, (512, 256), interpolation=cv2.INTER_LINEAR))
    if shape[1] > 1:
        white = (out[0, :, :, 0] > 127).mean()
        assert abs(white - (shape[1] - shape[1] // 2) / shape[1]) < 0.02


@pytest.mark.parametrize(
    ("image", "message"),
    [
        (np.zeros((10, 10), np.uint8), "HxWx3"),
        (np.zeros((10, 10, 4), np.uint8), "HxWx3"),
        (np.zeros((10, 10, 3), np.float32), "uint8"),
        (np.zeros((0, 10, 3), np.uint8), "empty"),
        ("not an image", "not a numpy array"),
    ],
)
def test_bad_images_give_one_clear_error(image: object, message: str) -> None:
    with pytest.raises(ImageError, match=message) as info:
        resize_batch([np.zeros((4, 4, 3), np.uint8), image], (64, 32))  # type: ignore[list-item]
    assert str(info.value).startswith("image 1 ")
    assert "\n" not in str(info.value)
