"""ENet (Paszke et al. 2016) for semantic segmentation: one stem and one branch (see ``inference.stages``)."""

from __future__ import annotations

import torch
from torch import nn

from inference.stages import ENetBranch, ENetStem
from inference.variant import CITYSCAPES_ENET, ENetVariant


class ENet(nn.Module):
    """Class logits (N, num_classes, H, W) for an (N, 3, H, W) image batch; H and W multiples of 8."""

    def __init__(self, num_classes: int = 19, variant: ENetVariant = CITYSCAPES_ENET) -> None:
        super().__init__()
        self.num_classes = num_classes
        self.variant = variant
        self.stem = ENetStem(variant)
        self.branch = ENetBranch(num_classes, variant)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        features, indices1, indices2 = self.stem(x)
        return self.branch(features, indices1, indices2)


def enet(num_classes: int = 19, variant: ENetVariant = CITYSCAPES_ENET) -> ENet:
    """An untrained ENet in eval mode; load weights with ``inference.checkpoints.load_model``."""
    return ENet(num_classes, variant).eval()
