"""One network at a time, for the benchmarks: ENet's train ids, or LaneNet's lane instances.

The batch job's ``NetworkRunner`` always runs both networks; a benchmark needs one, and on a CPU
the other would double the time. These are built of the runner's own pieces (``Placement``,
``inference.runtimes.open_network``, ``LaneClustering``), so their outputs are the runner's (a test
checks it). Each lane
output carries its time per frame in ms: the batch's pre-processing and forward time shared by its
frames, plus that frame's own clustering.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from common.horizon import DEFAULT_HORIZON_FRACTION, horizon_rows
from evaluation.cityscapes_labels import N_CLASSES
from evaluation.errors import EvaluationError
from inference.config import InferenceConfig
from inference.hardware import Placement
from inference.lanes import LaneClustering
from inference.meta import ENET, LANENET, ModelInfo
from inference.preprocess import check_image
from inference.runtimes import open_network


class LaneOutput(NamedTuple):
    """One frame's lane instances (uint8, cluster id + 1, at LaneNet's size) and its time in ms."""

    instances: np.ndarray
    n_lanes: int
    ms: float


def _batches(images: Sequence[np.ndarray], size: int) -> list[Sequence[np.ndarray]]:
    for i, image in enumerate(images):
        check_image(image, i)
    return [images[start : start + size] for start in range(0, len(images), size)]


class LaneModel:
    """LaneNet and the runner's clustering; ``predict`` gives lane instances of BGR frames."""

    def __init__(
        self, config: InferenceConfig | None = None, *, horizon_fraction: float = DEFAULT_HORIZON_FRACTION
    ) -> None:
        self.config = config = config or InferenceConfig()
        self.place = Placement.resolve(config)
        self.network = open_network(config.lanenet_weights, LANENET, self.place, config.compile)
        self.info: ModelInfo = self.network.info
        self.spec = self.info.meta.preprocessing
        self.horizon_rows = horizon_rows(self.spec.input_size[1], horizon_fraction)
        self.cluster = LaneClustering(config, self.horizon_rows, self.place.device)

    @property
    def device(self) -> str:
        return str(self.place.device)

    @property
    def batch_size(self) -> int:
        return self.place.batch_size

    def warm_up(self) -> None:
        """One more blank pass (the network was warmed up when opened)."""
        self.network.warm_up()

    def predict(self, images: Sequence[np.ndarray]) -> list[LaneOutput]:
        """Lane instances of each BGR uint8 image (``ImageError`` for one that is not HxWx3 uint8)."""
        outputs: list[LaneOutput] = []
        for batch in _batches(images, self.batch_size):
            result = self.network.forward(batch)
            binary, embedding = result.arrays
            shared_ms = result.preprocess_ms + result.forward_ms
            for i in range(len(batch)):
                clusters = self.cluster(embedding[i], binary[i])
                outputs.append(LaneOutput(clusters.instances, clusters.n_lanes, shared_ms + clusters.ms))
        return outputs


class SegmentationModel:
    """ENet on its own; ``predict`` gives Cityscapes train ids at ENet's output size."""

    def __init__(self, config: InferenceConfig | None = None) -> None:
        self.config = config = config or InferenceConfig()
        self.place = Placement.resolve(config)
        self.network = open_network(config.enet_weights, ENET, self.place, config.compile)
        self.info: ModelInfo = self.network.info
        if self.info.meta.num_classes != N_CLASSES:
            raise EvaluationError(
                f"checkpoint {self.info.path.name} predicts {self.info.meta.num_classes} classes; "
                f"the Cityscapes benchmark needs the {N_CLASSES} train ids."
            )
        self.spec = self.info.meta.preprocessing

    @property
    def device(self) -> str:
        return str(self.place.device)

    @property
    def batch_size(self) -> int:
        return self.place.batch_size

    def predict(self, images: Sequence[np.ndarray]) -> list[np.ndarray]:
        """(H, W) uint8 train ids of each BGR uint8 image, at ENet's input size."""
        outputs: list[np.ndarray] = []
        for batch in _batches(images, self.batch_size):
            outputs.extend(self.network.forward(batch).arrays[0])
        return outputs
