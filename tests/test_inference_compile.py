"""torch.compile: the networks trace as one graph, and the inductor-compiled runner agrees with the eager
one on a real frame (about 1-3 minutes of compilation on 2 cores, the slowest test of the suite)."""

from __future__ import annotations

import cv2
import numpy as np
import torch

from inference.config import InferenceConfig
from inference.enet import enet
from inference.runner import NetworkRunner
from inference.torch_runtime import SegmentationHead


def test_enet_predictor_traces_as_one_graph() -> None:
    torch._dynamo.reset()
    model = SegmentationHead(enet())
    compiled = torch.compile(model, fullgraph=True, backend="aot_eager", dynamic=False)
    x = torch.randn(2, 3, 64, 128, generator=torch.Generator().manual_seed(0))
    with torch.inference_mode():
        assert torch.equal(compiled(x), model(x))
    torch._dynamo.reset()


def test_compiled_runner_matches_eager(shared) -> None:
    settings = {
        "enet_weights": shared / "models" / "enet_cityscapes.pth",
        "lanenet_weights": shared / "models" / "lanenet_tusimple.pth",
        "device": "cpu",
        "batch_size": 2,
    }
    image = cv2.imread(str(shared / "frames" / "aveiro" / "aveiro_street.jpg"))
    eager = NetworkRunner(InferenceConfig(**settings)).run([image])[0]  # type: ignore[arg-type]
    compiled_runner = NetworkRunner(InferenceConfig(**settings, compile=True))  # type: ignore[arg-type]
    assert hasattr(compiled_runner.lane_detector.module, "_orig_mod")  # really compiled
    compiled = compiled_runner.run([image])[0]  # one frame in a batch of 2: padded, not recompiled
    assert (compiled.enet_trainids == eager.enet_trainids).mean() > 0.999
    assert (compiled.lanenet_binary == eager.lanenet_binary).mean() > 0.999
    assert np.abs(compiled.lanenet_embedding.astype(np.float32) - eager.lanenet_embedding).max() < 1e-2
