"""One network at a time, for the benchmarks: ENet's train ids, or LaneNet's lane instances.

The batch job's ``NetworkRunner`` always runs both networks; a benchmark needs one, and on a CPU
the other would double the time. These use the same pieces as the runner (``load_model``, its
pre-processing, its argmax predictors, the same mean-shift call with the same settings), so their
outputs are the runner's (a test checks it). Each output carries its time per frame in ms: the
batch's pre-processing and forward time shared by its frames, plus that frame's own clustering.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import torch

from inference.checkpoints import LoadedModel, load_model
from inference.config import InferenceConfig
from inference.evaluation.cityscapes_labels import N_CLASSES
from inference.evaluation.errors import EvaluationError
from inference.hardware import resolve_device, resolve_half, set_threads
from inference.meanshift import cluster_lane_pixels
from inference.preprocess import check_image, normalise, resize_batch
from inference.runner import LanePredictor, SegmentationPredictor


class _Placement:
    """Device, precision and threads decided once, as the runner does."""

    def __init__(self, config: InferenceConfig) -> None:
        self.config = config
        self.device = resolve_device(config.device)
        self.half = resolve_half(config.half, self.device)
        self.dtype = torch.float16 if self.half else torch.float32
        self.threads = set_threads(config.threads)
        # as the runner: None = 1 frame per pass on the CPU (fastest per frame there), 8 on CUDA
        self.batch_size = config.batch_size or (8 if self.device.type == "cuda" else 1)


class LaneOutput(NamedTuple):
    """One frame's lane instances (uint8, cluster id + 1, at LaneNet's size) and its time in ms."""

    instances: np.ndarray
    n_lanes: int
    ms: float


class LaneModel:
    """LaneNet and the runner's clustering; ``predict`` gives lane instances of BGR frames."""

    def __init__(self, config: InferenceConfig | None = None) -> None:
        self.config = config = config or InferenceConfig()
        self.place = _Placement(config)
        self.loaded: LoadedModel = load_model(config.lanenet_weights, arch="lanenet")
        self.spec = self.loaded.meta.preprocessing
        self.net = LanePredictor(self.loaded.model).to(self.place.device, self.place.dtype).eval()
        self.horizon_rows = round(config.horizon_fraction * self.spec.input_size[1])

    @property
    def device(self) -> str:
        return str(self.place.device)

    @property
    def batch_size(self) -> int:
        return self.place.batch_size

    def warm_up(self) -> None:
        """One forward pass on a blank batch, so that the first frame's run time is not the one-off
        set-up of the CPU/GPU kernels (seconds on a CPU), which the benchmark would count."""
        width, height = self.spec.input_size
        blank = np.zeros((self.batch_size, height, width, 3), dtype=np.uint8)
        with torch.inference_mode():
            self.net(normalise(blank, self.spec, self.place.device, self.place.dtype))

    def _cluster(self, embedding: np.ndarray, binary: np.ndarray) -> tuple[np.ndarray, int]:
        mask = binary == 1
        mask[: self.horizon_rows] = False
        dev = self.place.device
        result = cluster_lane_pixels(
            embedding,
            mask,
            bandwidth=self.config.bandwidth,
            method=self.config.clustering,
            max_points=self.config.max_cluster_points,
            seed=self.config.seed,
            **({"device": dev} if dev.type == "cuda" else {}),
        )
        return result.instances, result.n_clusters

    def predict(self, images: Sequence[np.ndarray]) -> list[LaneOutput]:
        """Lane instances of each BGR uint8 image (``ImageError`` for one that is not HxWx3 uint8)."""
        for i, image in enumerate(images):
            check_image(image, i)
        outputs: list[LaneOutput] = []
        for start in range(0, len(images), self.batch_size):
            batch = images[start : start + self.batch_size]
            t0 = time.perf_counter()
            with torch.inference_mode():
                x = normalise(
                    resize_batch(batch, self.spec.input_size), self.spec, self.place.device, self.place.dtype
                )
                binary, embedding = self.net(x)
                binary, embedding = binary.cpu().numpy(), embedding.cpu().numpy()
            shared_ms = 1000.0 * (time.perf_counter() - t0) / len(batch)
            for i in range(len(batch)):
                t1 = time.perf_counter()
                instances, n_lanes = self._cluster(embedding[i], binary[i])
                outputs.append(
                    LaneOutput(instances, n_lanes, shared_ms + 1000.0 * (time.perf_counter() - t1))
                )
        return outputs


class SegmentationModel:
    """ENet on its own; ``predict`` gives Cityscapes train ids at ENet's output size."""

    def __init__(self, config: InferenceConfig | None = None) -> None:
        self.config = config = config or InferenceConfig()
        self.place = _Placement(config)
        self.loaded: LoadedModel = load_model(config.enet_weights, arch="enet")
        if self.loaded.meta.num_classes != N_CLASSES:
            raise EvaluationError(
                f"checkpoint {self.loaded.path.name} predicts {self.loaded.meta.num_classes} classes; "
                f"the Cityscapes benchmark needs the {N_CLASSES} train ids."
            )
        self.spec = self.loaded.meta.preprocessing
        self.net = SegmentationPredictor(self.loaded.model).to(self.place.device, self.place.dtype).eval()

    @property
    def device(self) -> str:
        return str(self.place.device)

    @property
    def batch_size(self) -> int:
        return self.place.batch_size

    def predict(self, images: Sequence[np.ndarray]) -> list[np.ndarray]:
        """(H, W) uint8 train ids of each BGR uint8 image, at ENet's input size."""
        for i, image in enumerate(images):
            check_image(image, i)
        outputs: list[np.ndarray] = []
        for start in range(0, len(images), self.batch_size):
            batch = images[start : start + self.batch_size]
            with torch.inference_mode():
                x = normalise(
                    resize_batch(batch, self.spec.input_size), self.spec, self.place.device, self.place.dtype
                )
                outputs.extend(self.net(x).cpu().numpy())
        return outputs
