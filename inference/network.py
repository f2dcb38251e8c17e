"""One network on batches of frames, whatever runs it: the one way a model runs here (the batch job,
the evaluation and the benchmarks).

``Network`` is what every runtime gives (``inference.runtimes.open_network`` picks the placement's:
OpenVINO or torch, ``inference.openvino_runtime`` / ``inference.torch_runtime``, which build on this
module and are not imported by it). Per batch it resizes each BGR
frame to the network's input (``cv2.resize``, never cropping), hands the uint8 pixels to the runtime
(``submit``: the forward pass starts, and may run while the caller does other work) and gives the
argmax maps, and LaneNet's embedding, as numpy arrays with the time spent per frame (``result``).
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from inference.hardware import Placement
from inference.meta import ModelInfo
from inference.preprocess import Preprocessing, resize_batch


@dataclass(frozen=True, slots=True)
class BatchOutputs:
    """One batch through one network: its outputs (numpy, one row per frame) and ms per frame."""

    arrays: tuple[np.ndarray, ...]
    preprocess_ms: float
    forward_ms: float


class Pending(Protocol):
    """A batch submitted to a network; ``result()`` waits for it."""

    def result(self) -> BatchOutputs: ...


@dataclass(frozen=True, slots=True)
class Done:
    """A batch whose outputs are there already (a synchronous runtime)."""

    outputs: BatchOutputs

    def result(self) -> BatchOutputs:
        return self.outputs


class Network(ABC):
    """A network placed on its runtime (see the module docstring); ``info`` says what it is."""

    info: ModelInfo
    placement: Placement
    #: What the user should be told about how the network was opened (a model cache rebuilt, say).
    warnings: tuple[str, ...] = ()

    @property
    def spec(self) -> Preprocessing:
        return self.info.meta.preprocessing

    @property
    def batch_size(self) -> int:
        return self.placement.batch_size

    def submit(self, images: Sequence[np.ndarray]) -> Pending:
        """Start the forward pass of at most ``batch_size`` BGR uint8 images."""
        t0 = time.perf_counter()
        pixels = resize_batch(images, self.spec.input_size)
        return self._submit(pixels, 1000.0 * (time.perf_counter() - t0) / max(len(images), 1))

    def forward(self, images: Sequence[np.ndarray]) -> BatchOutputs:
        return self.submit(images).result()

    def warm_up(self) -> None:
        """One pass on a blank full batch, so that the one-off set-up of the kernels is paid now. The
        batch job does not: its first real batch pays it, and is flagged ``warm_up`` in the outputs
        (a blank pass would cost that batch's time again)."""
        width, height = self.spec.input_size
        self.forward([np.zeros((height, width, 3), np.uint8)] * self.batch_size)

    def close(self) -> None:  # noqa: B027 - a synchronous runtime has nothing in flight
        """Wait for whatever is still in flight (a batch submitted and never collected), so that the
        runtime is never torn down under a running request, and release what the runtime holds; the
        network is not used afterwards."""

    @abstractmethod
    def _submit(self, pixels: np.ndarray, preprocess_ms: float) -> Pending:
        """Start the forward pass of (N, H, W, 3) uint8 BGR pixels at the network's input size (a batch
        of the network's own, resized for it: the runtime may change it in place)."""
