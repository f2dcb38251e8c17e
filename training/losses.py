"""The training losses: ENet's weighted cross-entropy, and LaneNet's dice and discriminative losses.

- ``enet_class_weights``: ``w_c = 1 / ln(c + p_c)`` (ENet paper, c = 1.02), ``p_c`` the share of class
  ``c`` among the labelled pixels: rare classes weigh up to ``1 / ln(1.02)`` ~ 50.
- ``segmentation_loss``: cross-entropy over the train ids with 255 ignored (the weighted mean when
  weights are given, as ``torch.nn.functional.cross_entropy`` defines it).
- ``dice_loss``: ``1 - (2 sum(p t) + s) / (sum(p) + sum(t) + s)`` over the whole batch, ``p`` the
  softmax probability of the lane class, ``t`` the lane mask, ``s`` a smoothing count.
- ``discriminative_loss`` (De Brabandere, Neven, Van Gool 2017), per image, over its ``C`` instances
  (background 0 excluded), ``mu_c`` the mean embedding of instance ``c``:
  ``L_var = 1/C sum_c 1/N_c sum_i [||mu_c - x_i|| - delta_v]_+^2``,
  ``L_dist = 1/(C(C-1)) sum_{c != c'} [2 delta_d - ||mu_c - mu_c'||]_+^2`` (0 when C < 2),
  ``L_reg = 1/C sum_c ||mu_c||``; each term is averaged over the images of the batch (an image
  without instances counts 0), and ``L = a L_var + b L_dist + g L_reg``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F

IGNORE = 255


def _at_least_float32(x: torch.Tensor) -> torch.Tensor:
    """Losses are summed over many pixels: never in half precision."""
    return x.to(torch.promote_types(x.dtype, torch.float32))


def enet_class_weights(pixel_counts: np.ndarray, c: float = 1.02) -> np.ndarray:
    """Per-class weights ``1 / ln(c + p_class)`` from per-class labelled-pixel counts (float32)."""
    counts = np.asarray(pixel_counts, np.float64)
    total = counts.sum()
    share = counts / total if total > 0 else np.zeros_like(counts)
    return (1.0 / np.log(c + share)).astype(np.float32)


def segmentation_loss(
    logits: torch.Tensor, target: torch.Tensor, weights: torch.Tensor | None = None
) -> torch.Tensor:
    """Cross-entropy of (N, C, H, W) logits against (N, H, W) train ids, 255 ignored."""
    return F.cross_entropy(logits, target.long(), weight=weights, ignore_index=IGNORE)


def dice_loss(logits: torch.Tensor, target: torch.Tensor, smooth: float = 1.0) -> torch.Tensor:
    """Soft dice loss of the lane class (channel 1 of (N, 2, H, W) logits) against a (N, H, W) 0/1 mask."""
    prob = torch.softmax(_at_least_float32(logits), dim=1)[:, 1]
    truth = (target > 0).to(prob.dtype)
    overlap = (prob * truth).sum()
    return 1.0 - (2.0 * overlap + smooth) / (prob.sum() + truth.sum() + smooth)


class DiscriminativeTerms(NamedTuple):
    """The discriminative loss's weighted total and its three unweighted terms (batch means)."""

    total: torch.Tensor
    variance: torch.Tensor
    distance: torch.Tensor
    regularisation: torch.Tensor


def _image_terms(
    embedding: torch.Tensor, instances: torch.Tensor, delta_v: float, delta_d: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(L_var, L_dist, L_reg) of one (D, H, W) embedding with its (H, W) instance map."""
    dim = embedding.shape[0]
    labels = instances.reshape(-1).long()
    points = embedding.reshape(dim, -1)
    keep = labels > 0
    zero = embedding.sum() * 0.0  # keeps the graph (and the dtype) for an image without lanes
    if not bool(keep.any()):
        return zero, zero, zero
    ids, inverse = torch.unique(labels[keep], return_inverse=True)
    count = ids.numel()
    x = points[:, keep].t()  # (P, D)
    sums = torch.zeros((count, dim), dtype=x.dtype, device=x.device).index_add_(0, inverse, x)
    sizes = torch.bincount(inverse, minlength=count).to(x.dtype)
    means = sums / sizes[:, None]
    pull = torch.clamp(torch.linalg.vector_norm(x - means[inverse], dim=1) - delta_v, min=0.0) ** 2
    variance = (
        torch.zeros(count, dtype=x.dtype, device=x.device).index_add_(0, inverse, pull) / sizes
    ).mean()
    if count > 1:
        gaps = torch.linalg.vector_norm(means[:, None, :] - means[None, :, :], dim=2)
        push = torch.clamp(2.0 * delta_d - gaps, min=0.0) ** 2
        off_diagonal = ~torch.eye(count, dtype=torch.bool, device=x.device)
        distance = push[off_diagonal].sum() / (count * (count - 1))
    else:
        distance = zero
    regularisation = torch.linalg.vector_norm(means, dim=1).mean()
    return variance, distance, regularisation


def discriminative_loss(
    embedding: torch.Tensor,
    instances: torch.Tensor,
    delta_v: float = 0.5,
    delta_d: float = 3.0,
    var_weight: float = 1.0,
    dist_weight: float = 1.0,
    reg_weight: float = 0.001,
) -> DiscriminativeTerms:
    """The discriminative loss of (N, D, H, W) embeddings against (N, H, W) lane instances (0 = none)."""
    if embedding.ndim != 4 or instances.shape != (embedding.shape[0], *embedding.shape[2:]):
        raise ValueError(
            f"embeddings {tuple(embedding.shape)} and instances {tuple(instances.shape)} do not match."
        )
    terms = [
        _image_terms(_at_least_float32(e), m, delta_v, delta_d)
        for e, m in zip(embedding, instances, strict=True)
    ]
    variance, distance, regularisation = (torch.stack(t).mean() for t in zip(*terms, strict=True))
    total = var_weight * variance + dist_weight * distance + reg_weight * regularisation
    return DiscriminativeTerms(total, variance, distance, regularisation)
