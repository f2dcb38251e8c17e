"""The training losses against values worked out by hand on tiny inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from training.losses import (
    dice_loss,
    discriminative_loss,
    enet_class_weights,
    segmentation_loss,
)


def _lane_logits(probabilities: list[list[float]]) -> torch.Tensor:
    """(1, 2, H, W) logits whose softmax gives these lane-class probabilities."""
    p = torch.tensor(probabilities, dtype=torch.float64)
    return torch.stack([torch.zeros_like(p), torch.log(p / (1 - p))])[None]


def test_dice_loss_on_a_2x2_case() -> None:
    logits = _lane_logits([[0.9, 0.2], [0.6, 0.1]])
    target = torch.tensor([[[1, 0], [1, 0]]])
    # overlap 0.9 + 0.6 = 1.5, sum(p) = 1.8, sum(t) = 2
    assert float(dice_loss(logits, target, smooth=0.0)) == pytest.approx(1 - 3.0 / 3.8, abs=1e-12)
    assert float(dice_loss(logits, target, smooth=1.0)) == pytest.approx(1 - 4.0 / 4.8, abs=1e-12)


def test_dice_loss_is_zero_for_a_perfect_prediction_and_counts_the_whole_batch() -> None:
    sure = _lane_logits([[1 - 1e-12, 1e-12], [1e-12, 1 - 1e-12]])
    target = torch.tensor([[[1, 0], [0, 1]]])
    assert float(dice_loss(sure, target, smooth=0.0)) == pytest.approx(0.0, abs=1e-9)
    # two images: sums run over both (2 * (1.5 + 0) / (1.8 + 0.4 + 2 + 0)), not a mean of per-image dice
    other = _lane_logits([[0.2, 0.2], [0.0 + 1e-300, 0.0 + 1e-300]])
    both = torch.cat([_lane_logits([[0.9, 0.2], [0.6, 0.1]]), other])
    targets = torch.tensor([[[1, 0], [1, 0]], [[0, 0], [0, 0]]])
    assert float(dice_loss(both, targets, smooth=0.0)) == pytest.approx(1 - 3.0 / 4.2, abs=1e-9)


def _embedding(points: list[tuple[float, float]]) -> torch.Tensor:
    """(1, 2, 1, W) embeddings of a row of pixels."""
    return torch.tensor(points, dtype=torch.float64).t().reshape(1, 2, 1, len(points))


def test_discriminative_loss_on_two_clusters_with_known_means() -> None:
    # instance 1: (0,0), (2,0) -> mean (1,0); instance 2: (0,3), (0,5) -> mean (0,4); background ignored
    emb = _embedding([(0, 0), (2, 0), (0, 3), (0, 5), (100, 100)])
    inst = torch.tensor([[[1, 1, 2, 2, 0]]])
    terms = discriminative_loss(emb, inst, delta_v=0.5, delta_d=3.0, reg_weight=0.001)
    # every point is 1 from its mean: (1 - 0.5)^2 = 0.25 for each point and each cluster
    assert float(terms.variance) == pytest.approx(0.25)
    # ||mu1 - mu2|| = sqrt(17) < 2 * delta_d = 6: (6 - sqrt 17)^2, the same for both ordered pairs
    assert float(terms.distance) == pytest.approx((6 - math.sqrt(17)) ** 2)
    assert float(terms.regularisation) == pytest.approx((1 + 4) / 2)
    assert float(terms.total) == pytest.approx(0.25 + (6 - math.sqrt(17)) ** 2 + 0.001 * 2.5)


def test_discriminative_loss_margins_and_batch_mean() -> None:
    # tight clusters (within delta_v of their means) far apart (beyond 2 delta_d): only the regulariser
    emb = _embedding([(0.0, 0.0), (0.4, 0.0), (10.0, 0.0), (10.0, 0.4)])
    inst = torch.tensor([[[1, 1, 2, 2]]])
    terms = discriminative_loss(emb, inst, delta_v=0.5, delta_d=3.0)
    assert float(terms.variance) == 0.0
    assert float(terms.distance) == 0.0
    assert float(terms.regularisation) == pytest.approx((0.2 + math.hypot(10.0, 0.2)) / 2)
    # an image without lanes counts 0 in each batch mean; a single cluster has no distance term
    lone = _embedding([(0, 0), (3, 0), (9, 9), (9, 9)])
    batch = torch.cat([emb, lone])
    insts = torch.cat([inst, torch.tensor([[[1, 1, 0, 0]]])])
    mixed = discriminative_loss(batch, insts, delta_v=0.5, delta_d=3.0)
    assert float(mixed.variance) == pytest.approx((0 + 1.0**2) / 2)  # lone: both points 1.5 away
    assert float(mixed.distance) == 0.0
    empty = discriminative_loss(emb, torch.zeros_like(inst))
    assert float(empty.total) == 0.0


def test_discriminative_loss_gradient_pulls_points_to_their_mean() -> None:
    emb = _embedding([(0, 0), (2, 0)]).requires_grad_(True)
    terms = discriminative_loss(emb, torch.tensor([[[1, 1]]]), delta_v=0.5, delta_d=3.0, reg_weight=0.0)
    terms.total.backward()
    grad = emb.grad[0, :, 0, :]  # (2 dims, 2 points)
    assert float(grad[0, 0]) < 0 < float(grad[0, 1])  # descending moves both points towards x = 1


def test_enet_class_weights_are_one_over_log_c_plus_share() -> None:
    weights = enet_class_weights(np.array([90, 10, 0]), c=1.02)
    expected = [1 / math.log(1.02 + 0.9), 1 / math.log(1.02 + 0.1), 1 / math.log(1.02)]
    np.testing.assert_allclose(weights, expected, rtol=1e-6)


def test_segmentation_loss_ignores_255() -> None:
    logits = torch.tensor([[[[2.0, 0.0]], [[0.0, 5.0]]]])  # (1, 2 classes, 1, 2)
    target = torch.tensor([[[0, 255]]], dtype=torch.uint8)
    # only the first pixel counts: -log softmax(2, 0)[0]
    assert float(segmentation_loss(logits, target)) == pytest.approx(math.log(1 + math.exp(-2.0)))
    weighted = segmentation_loss(logits, torch.tensor([[[0, 1]]]), torch.tensor([1.0, 3.0]))
    per_pixel = [math.log(1 + math.exp(-2.0)), math.log(1 + math.exp(-5.0))]
    assert float(weighted) == pytest.approx((per_pixel[0] + 3 * per_pixel[1]) / 4)
