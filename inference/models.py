"""``build_model(meta)``: the untrained module of the architecture and layout a checkpoint describes."""

from __future__ import annotations

from torch import nn

from inference.enet import ENet
from inference.lanenet import LaneNet
from inference.meta import ENET, LANENET, ModelMeta


def build_model(meta: ModelMeta) -> nn.Module:
    """An untrained module of the architecture, layout and output sizes ``meta`` describes, in eval mode."""
    if meta.arch == ENET:
        return ENet(meta.num_classes, meta.variant).eval()
    if meta.arch == LANENET:
        return LaneNet(meta.embedding_dim, meta.num_classes, meta.variant).eval()
    raise ValueError(f"unknown architecture {meta.arch!r}")
