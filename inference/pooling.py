"""2x2 max pooling that returns where each maximum was, and the matching max unpooling, ONNX-exportable.

ENet's upsampling bottlenecks put values back where the matching downsampling found its maxima
(``MaxPool2d(return_indices=True)`` + ``MaxUnpool2d``). ``MaxUnpool2d`` is the known obstacle when
exporting ENet to ONNX, and OpenVINO runs a max pooling with indices on its reference kernel. Here
the pooling is four plain max poolings (the window, its top row, its left column, its first pixel),
from which the maximum's place follows by comparisons, and the flat indices by arithmetic; unpooling
is a ``scatter`` into zeros (ONNX ScatterElements) over the pixels with their channels last, the
layout OpenVINO's convolutions keep on the CPU. The same code runs eagerly, under ``torch.compile``,
in ONNX and in OpenVINO, and gives exactly PyTorch's values and indices (ties go to the first maximum
in row-major order, as there). In OpenVINO both networks run faster than with the four strided views
of each window and a channels-first scatter this module used before (benchmarks/RESULTS.md).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def max_pool2x2_with_indices(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """2x2 stride-2 max pooling of (N, C, H, W), H and W even.

    Returns the pooled (N, C, H/2, W/2) values and, like ``F.max_pool2d(return_indices=True)``, the
    int64 index of each maximum in its (H x W) input plane.
    """
    pooled = F.max_pool2d(x, 2, stride=2)
    top = F.max_pool2d(x, (1, 2), stride=2)  # the window's top row: max(top_left, top_right)
    left = F.max_pool2d(x, (2, 1), stride=2)  # its left column: max(top_left, bottom_left)
    top_left = F.max_pool2d(x, 1, stride=2)
    # Strict comparisons, so that on a tie the earlier pixel (row-major) wins, as in MaxPool2d:
    # the bottom row holds the maximum iff it beats the top row's; then its right pixel does iff the
    # maximum beats the left column (the top-left is below the maximum already); in the top row, the
    # right pixel does iff the row's maximum beats the top-left. Logical ops rather than a boolean
    # ``where``, which onnxruntime does not implement.
    pick_bottom = pooled > top
    pick_right = (pick_bottom & (pooled > left)) | (~pick_bottom & (top > top_left))
    width = x.shape[-1]
    rows = torch.arange(x.shape[-2] // 2, device=x.device).view(-1, 1) * (2 * width)
    cols = torch.arange(width // 2, device=x.device).view(1, -1) * 2
    indices = (rows + cols) + pick_bottom.long() * width + pick_right.long()
    return pooled, indices


def max_unpool2x2(y: torch.Tensor, indices: torch.Tensor) -> torch.Tensor:
    """Each value of ``y`` (N, C, h, w) put at ``indices`` in a zero (N, C, 2h, 2w) map (``MaxUnpool2d``)."""
    n, c, h, w = y.shape
    values = y.permute(0, 2, 3, 1).reshape(n, h * w, c)
    places = indices.permute(0, 2, 3, 1).reshape(n, h * w, c)
    unpooled = torch.scatter(values.new_zeros((n, 4 * h * w, c)), 1, places, values)
    return unpooled.view(n, 2 * h, 2 * w, c).permute(0, 3, 1, 2)
