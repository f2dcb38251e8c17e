"""One network on a batch of frames, the one way a model runs here (the batch job and the benchmarks).

A ``Predictor`` holds a loaded checkpoint placed on its device: per batch it resizes each BGR frame to
the network's input (never cropping), normalises the batch as the checkpoint says, runs one forward
pass under ``torch.inference_mode`` and returns the argmax maps (and LaneNet's embedding) as numpy
arrays, with the time spent per frame. A compiled predictor pads a short batch to its fixed size
rather than recompile.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from inference.checkpoints import LoadedModel
from inference.errors import ConfigError
from inference.hardware import Placement
from inference.preprocess import Preprocessing, normalise, resize_batch


def class_map(logits: torch.Tensor) -> torch.Tensor:
    """Argmax over the class axis as uint8 (first maximum on ties).

    ``max(dim=1).indices`` rather than ``argmax(dim=1)``: same result, but ~4x faster on the CPU for
    ENet's (N, 19, 512, 1024) logits (argmax over a non-innermost axis takes a slow path).
    """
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
HEADS: dict[str, Callable[[nn.Module], nn.Module]] = {"enet": SegmentationHead, "lanenet": LaneHead}


@dataclass(frozen=True, slots=True)
class BatchOutputs:
    """One batch through one network: its outputs (numpy, one row per frame) and ms per frame."""

    arrays: tuple[np.ndarray, ...]
    preprocess_ms: float
    forward_ms: float


class Predictor:
    """A loaded checkpoint on ``placement``'s device, eager or ``torch.compile``d (see the module)."""

    def __init__(self, loaded: LoadedModel, placement: Placement, compile: bool = False) -> None:
        self.loaded = loaded
        self.placement = placement
        self.compiled = compile
        module = HEADS[loaded.meta.arch](loaded.model).to(placement.device, placement.dtype).eval()
        self.module: Callable[..., object] = torch.compile(module, dynamic=False) if compile else module
        if compile:
            self._warm_up()

    @property
    def spec(self) -> Preprocessing:
        return self.loaded.meta.preprocessing

    def _warm_up(self) -> None:
        """Compile the graph now, on a blank full batch, so a job pays it once and up front."""
        try:
            self.forward([np.zeros((8, 8, 3), dtype=np.uint8)] * self.placement.batch_size)
        except Exception as exc:  # inductor reports a missing compiler etc. as many exception types
            first = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__
            raise ConfigError(f"torch.compile failed ({first}); run with compile=False.") from None

    def _sync(self) -> None:
        if self.placement.device.type == "cuda":
            torch.cuda.synchronize(self.placement.device)

    def forward(self, images: Sequence[np.ndarray]) -> BatchOutputs:
        """The network's outputs for at most ``placement.batch_size`` BGR uint8 images."""
        n = len(images)
        t0 = time.perf_counter()
        pixels = resize_batch(images, self.spec.input_size)
        pad = self.placement.batch_size - n if self.compiled else 0
        if pad > 0:  # a compiled graph is specialised to the batch size: pad rather than recompile
            pixels = np.concatenate([pixels, np.zeros((pad, *pixels.shape[1:]), np.uint8)])
        with torch.inference_mode():
            x = normalise(pixels, self.spec, self.placement.device, self.placement.dtype)
            self._sync()
            t1 = time.perf_counter()
            out = self.module(x)
            outputs = out if isinstance(out, tuple) else (out,)
            arrays = tuple(o[:n].cpu().numpy() for o in outputs)  # type: ignore[union-attr]
            t2 = time.perf_counter()
        return BatchOutputs(arrays, 1000.0 * (t1 - t0) / n, 1000.0 * (t2 - t1) / n)
