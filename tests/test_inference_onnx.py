"""ONNX export of both networks (no MaxUnpool in the graph) and onnxruntime agreement with PyTorch."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import onnx
import pytest

from inference.checkpoints import load_model
from inference.onnx_export import check_onnx, export_onnx

FRAMES = ["frames/aveiro/aveiro_street.jpg", "frames/tusimple/clip_0601_1494452927854312215/20.jpg"]


@pytest.fixture(scope="module")
def images(shared) -> list[np.ndarray]:
    return [cv2.imread(str(shared / f)) for f in FRAMES]


@pytest.mark.parametrize(
    ("checkpoint", "size", "outputs"),
    [
        ("enet_cityscapes.pth", (512, 256), ["logits"]),  # half ENet's trained size, for speed
        ("lanenet_tusimple.pth", (512, 256), ["binary_logits", "embedding"]),
    ],
)
def test_export_runs_in_onnxruntime_like_pytorch(
    shared, tmp_path: Path, images, checkpoint: str, size: tuple[int, int], outputs: list[str]
) -> None:
    loaded = load_model(shared / "models" / checkpoint)
    path = export_onnx(loaded, tmp_path / "model.onnx", input_size=size)
    graph = onnx.load(str(path)).graph
    ops = {node.op_type for node in graph.node}
    assert "MaxUnpool" not in ops and "ScatterElements" in ops  # unpooling as a plain scatter
    assert [o.name for o in graph.output] == outputs
    check = check_onnx(loaded, path, images, input_size=size)  # a batch of 2: the batch axis is dynamic
    assert check.argmax_agreement >= 0.999, check
    for name in outputs:
        assert check.p99_abs_diff[name] < 1e-3, check
        assert check.max_abs_diff[name] < 0.5, check
