"""LaneNet (Neven et al. 2018): ENet's stem shared by a binary lane branch and a pixel-embedding branch."""

from __future__ import annotations

import torch
from torch import nn

from inference.stages import ENetBranch, ENetStem
from inference.variant import TUSIMPLE_LANENET, ENetVariant


class LaneNet(nn.Module):
    """For an (N, 3, H, W) batch: binary logits (N, classes, H, W) and embeddings (N, embedding_dim, H, W)."""

    def __init__(
        self, embedding_dim: int = 4, num_classes: int = 2, variant: ENetVariant = TUSIMPLE_LANENET
    ) -> None:
        super().__init__()
        self.embedding_dim = embedding_dim
        self.num_classes = num_classes
        self.variant = variant
        self.stem = ENetStem(variant)
        self.binary = ENetBranch(num_classes, variant)
        self.embedding = ENetBranch(embedding_dim, variant)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        features, indices1, indices2 = self.stem(x)
        return self.binary(features, indices1, indices2), self.embedding(features, indices1, indices2)


def lanenet(embedding_dim: int = 4, num_classes: int = 2, variant: ENetVariant = TUSIMPLE_LANENET) -> LaneNet:
    """An untrained LaneNet in eval mode; load weights with ``inference.checkpoints.load_model``."""
    return LaneNet(embedding_dim, num_classes, variant).eval()
