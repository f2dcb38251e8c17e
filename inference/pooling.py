"""2x2 max pooling that returns where each maximum was, and the matching max unpooling, ONNX-exportable.

ENet's upsampling bottlenecks put values back where the matching downsampling found its maxima
(``MaxPool2d(return_indices=True)`` + ``MaxUnpool2d``). ``MaxUnpool2d`` is the known obstacle when
exporting ENet to ONNX. Here pooling compares the four strided views of each 2x2 window and builds
the flat indices by arithmetic, and unpooling is a ``scatter`` into zeros (ONNX ScatterElements).
The same code runs eagerly, under ``torch.compile`` and in ONNX, gives exactly PyTorch's values and
indices (ties go to the first maximum in row-major order, as there), and is no slower than the
built-in ops on the CPU.
"""

from __future__ import annotations

import torch


def max_pool2x2_with_indices(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """2x2 stride-2 max pooling of (N, C, H, W), H and W even.

    Returns the pooled (N, C, H/2, W/2) values and, like ``F.max_pool2d(return_indices=True)``, the
    int64 index of each maximum in its (H x W) input plane.
    """
    width = x.shape[-1]
    top_left, top_right = x[:, :, 0::2, 0::2], x[:, :, 0::2, 1::2]
    bottom_left, bottom_right = x[:, :, 1::2, 0::2], x[:, :, 1::2, 1::2]
    top = torch.maximum(top_left, top_right)
    bottom = torch.maximum(bottom_left, bottom_right)
    # Strict comparisons: on a tie the earlier element (row-major) wins, as in MaxPool2d. Logical ops
    # rather than a boolean ``where``, which onnxruntime does not implement.
    pick_bottom = bottom > top
    pick_right = (pick_bottom & (bottom_right > bottom_left)) | (~pick_bottom & (top_right > top_left))
    rows = torch.arange(x.shape[-2] // 2, device=x.device).view(-1, 1) * (2 * width)
    cols = torch.arange(width // 2, device=x.device).view(1, -1) * 2
    indices = (rows + cols) + pick_bottom.long() * width + pick_right.long()
    return torch.maximum(top, bottom), indices


def max_unpool2x2(y: torch.Tensor, indices: torch.Tensor) -> torch.Tensor:
    """Each value of ``y`` (N, C, h, w) put at ``indices`` in a zero (N, C, 2h, 2w) map (``MaxUnpool2d``)."""
    n, c, h, w = y.shape
    zeros = y.new_zeros((n, c, 4 * h * w))
    return torch.scatter(zeros, 2, indices.flatten(2), y.flatten(2)).view(n, c, 2 * h, 2 * w)
