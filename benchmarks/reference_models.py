"""The original implementations' recipe on our modules, the reference the speed benchmarks measure against.

``MaxPool2d(return_indices)`` + ``MaxUnpool2d`` (PyTorch's own), ``argmax`` over the logits, and the
weights exactly as the file stores them (LaneNet's 17,328 subnormal values kept), in torch eager.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import torch
import torch.nn.functional as F

import inference.blocks as blocks
from inference.checkpoints import load_model
from inference.formats import EXTERNAL_FORMATS, match_state_dict
from inference.models import build_model

ROOT = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def native_pooling() -> Iterator[None]:
    """Swap the blocks' pooling for PyTorch's MaxPool2d(return_indices) + MaxUnpool2d."""
    saved = blocks.max_pool2x2_with_indices, blocks.max_unpool2x2
    blocks.max_pool2x2_with_indices = lambda x: F.max_pool2d(x, 2, stride=2, return_indices=True)
    blocks.max_unpool2x2 = lambda y, i: F.max_unpool2d(y, i, 2, stride=2)
    try:
        yield
    finally:
        blocks.max_pool2x2_with_indices, blocks.max_unpool2x2 = saved


class ReferenceSegmentation(torch.nn.Module):
    def __init__(self, net: torch.nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).argmax(dim=1)


class ReferenceLanes(ReferenceSegmentation):
    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:  # type: ignore[override]
        binary, embedding = self.net(x)
        return binary.argmax(dim=1), embedding


def weights_as_stored(path: Path) -> torch.nn.Module:
    """The model with the file's weights untouched (no subnormal zeroing), as the original loads them."""
    loaded = load_model(path)
    state = torch.load(path, map_location="cpu", weights_only=True)
    fmt = next(f for f in EXTERNAL_FORMATS if f.name == loaded.meta.source_format)
    model = build_model(loaded.meta)
    model.load_state_dict(match_state_dict(state, model, fmt.rename_for(model), path.name))
    return model.eval()
