"""The torch runtime: the reference (eager), ``torch.compile``d, and the CUDA path.

The network's raw outputs go through a head that takes the argmax on the device (ENet's train ids;
LaneNet's lane mask and its embedding). Precision: float32; bfloat16 weights and activations
(``bf16``, CPU or CUDA); float16 (``fp16``, CUDA). A compiled network pads a short batch to its fixed
size rather than recompile.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch import nn

from inference.checkpoints import load_model
from inference.errors import ConfigError
from inference.hardware import Placement
from inference.meta import ENET, LANENET
from inference.network import BatchOutputs, Done, Network, Pending
from inference.preprocess import normalise

DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16, "fp16": torch.float16}


def class_map(logits: torch.Tensor) -> torch.Tensor:
    """Argmax over the class axis as uint8 (first maximum on ties).

    Of two classes (LaneNet's binary branch), whether the second beats the first: the same map, and
    OpenVINO's TopK for it was 3 % of LaneNet. Otherwise ``max(dim=1).indices`` rather than
    ``argmax(dim=1)``: same result, but ~4x faster on the CPU for ENet's (N, 19, 512, 1024) logits
    (argmax over a non-innermost axis takes a slow path).
    """
    if logits.shape[1] == 2:
        return (logits[:, 1] > logits[:, 0]).to(torch.uint8)
    return logits.max(dim=1).indices.to(torch.uint8)


class SegmentationHead(nn.Module):
    """ENet with the argmax folded in, so a compiled graph never writes the full-size logits out."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return class_map(self.net(x))


class LaneHead(nn.Module):
    """LaneNet returning the binary argmax (uint8) and the embedding (float32)."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        binary, embedding = self.net(x)
        return class_map(binary), embedding.float()


#: The head that turns each architecture's raw outputs into what the job keeps.
HEADS: dict[str, Callable[[nn.Module], nn.Module]] = {ENET: SegmentationHead, LANENET: LaneHead}


class TorchNetwork(Network):
    """A checkpoint in torch on ``placement``'s device, eager or ``torch.compile``d (see the module)."""

    def __init__(self, path: Path, arch: str, placement: Placement, compile: bool = False) -> None:
        loaded = load_model(path, arch=arch)
        self.info = loaded.info
        self.placement = placement
        self.compiled = compile
        self.device = torch.device(placement.device)
        self.dtype = DTYPES[placement.precision]
        module = HEADS[arch](loaded.model).to(self.device, self.dtype).eval()
        # on CUDA the compiled graphs are replayed as CUDA graphs: the launch overhead of small kernels goes
        mode = "reduce-overhead" if self.device.type == "cuda" else None
        self.module: Callable[..., object] = (
            torch.compile(module, dynamic=False, mode=mode) if compile else module
        )

    def warm_up(self) -> None:
        """Also compiles the graph, when compiled: a job pays it once and up front."""
        try:
            super().warm_up()
        except Exception as exc:  # inductor reports a missing compiler etc. as many exception types
            if not self.compiled:
                raise
            first = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__
            raise ConfigError(f"torch.compile failed ({first}); run with compile=False.") from None

    def _sync(self) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)

    def _submit(self, pixels: np.ndarray, preprocess_ms: float) -> Pending:
        n = pixels.shape[0]
        t0 = time.perf_counter()
        pad = self.batch_size - n if self.compiled else 0
        if pad > 0:  # a compiled graph is specialised to the batch size: pad rather than recompile
            pixels = np.concatenate([pixels, np.zeros((pad, *pixels.shape[1:]), np.uint8)])
        with torch.inference_mode():
            x = normalise(pixels, self.spec, self.device, self.dtype)
            self._sync()
            t1 = time.perf_counter()
            out = self.module(x)
            outputs = out if isinstance(out, tuple) else (out,)
            arrays = tuple(
                o[:n].float().cpu().numpy() if o.is_floating_point() else o[:n].cpu().numpy() for o in outputs
            )  # type: ignore[union-attr]
            t2 = time.perf_counter()
        pre = preprocess_ms + 1000.0 * (t1 - t0) / n
        return Done(BatchOutputs(arrays, pre, 1000.0 * (t2 - t1) / n))
