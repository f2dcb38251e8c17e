"""The batched runner: frames in; per frame ENet classes + road, LaneNet lane mask, embedding, lane instances.

Both networks are opened once (``InferenceConfig`` says which files, device, runtime, precision and
threads), each as a ``Network``, and warmed up. ``submit(frames)`` starts both forward passes of a
batch and returns at once; its ``result()`` waits for them and clusters each frame's lane pixels
below the horizon with mean shift (``inference.lanes``). The batch job submits the next batch before
it collects the previous one, so that on the OpenVINO runtime the networks run while the CPU does the
previous batch's clustering, post-processing and fusion. ``run``/``run_frames`` do both at once.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from common import status
from common.horizon import DEFAULT_HORIZON_FRACTION, horizon_rows
from inference.config import InferenceConfig
from inference.errors import ConfigError, ImageError
from inference.hardware import Placement
from inference.lanes import LaneClustering
from inference.meta import ENET, LANENET, ModelInfo
from inference.network import Network, Pending
from inference.preprocess import check_image
from inference.runtimes import open_network
from ingest.frame import Frame

if TYPE_CHECKING:
    from inference.model_cache import CachedModel


@dataclass(frozen=True, slots=True)
class Timings:
    """Milliseconds per frame: each batch's time shared equally by its frames (clustering is per frame)."""

    preprocess_ms: float
    enet_ms: float
    lanenet_ms: float
    clustering_ms: float


@dataclass(frozen=True, slots=True)
class NetworkOutputs:
    """What the two networks say about one frame, at their own input sizes.

    - ``enet_trainids``: (512, 1024) uint8 Cityscapes train ids (argmax of the 19 logits);
      ``enet_road``: the same size, bool, the checkpoint's "road" class.
    - ``lanenet_binary``: (256, 512) uint8, 1 = lane-line pixel (argmax of the binary branch, no row cleared).
    - ``lanenet_embedding``: (4, 256, 512) pixel embeddings (``InferenceConfig.embedding_dtype``).
    - ``lanenet_instances``: (256, 512) uint8, cluster id + 1 of each lane pixel below the horizon, 0 = none.
    - ``n_lanes``: number of clusters; ``cluster_capped``: the lane pixels exceeded the cap and were sampled.
    - ``image_size``: (width, height) of the frame as given, to map these maps back onto it.
    """

    enet_trainids: np.ndarray
    enet_road: np.ndarray
    lanenet_binary: np.ndarray
    lanenet_embedding: np.ndarray
    lanenet_instances: np.ndarray
    n_lanes: int
    cluster_capped: bool
    image_size: tuple[int, int]
    timings: Timings

    @property
    def timings_ms(self) -> dict[str, float]:
        """The timings keyed by stage name ("preprocess", "enet", "lanenet", "cluster")."""
        t = self.timings
        return {
            "preprocess": t.preprocess_ms,
            ENET: t.enet_ms,
            LANENET: t.lanenet_ms,
            "cluster": t.clustering_ms,
        }


@dataclass(frozen=True, slots=True)
class FrameOutputs:
    """An ingest frame and its outputs; ``outputs`` is None exactly when ``status != "ok"`` (``error``)."""

    frame: Frame
    outputs: NetworkOutputs | None
    status: str = "ok"
    error: str = ""


def as_float16(values: np.ndarray) -> np.ndarray:
    """float32 ``values`` as float16, rounded as numpy's ``astype`` rounds (to nearest, ties to even;
    the same bits): OpenCV's SIMD conversion, 20 times faster for an embedding (0.09 ms against 1.7)."""
    if values.ndim < 2 or values.shape[-1] < 8:  # OpenCV reads a tiny array as a scalar
        return values.astype(np.float16)
    rows = np.ascontiguousarray(values, np.float32).reshape(-1, values.shape[-1])
    return cv2.multiply(rows, 1.0, dtype=cv2.CV_16F).view(np.float16).reshape(values.shape)


class PendingFrames:
    """A batch of frames whose forward passes were started by ``NetworkRunner.submit``."""

    def __init__(self, runner: NetworkRunner, frames: Sequence[Frame]) -> None:
        self.runner, self.frames = runner, list(frames)
        self.records: list[FrameOutputs | None] = []
        self.good: list[int] = []
        for frame in frames:
            if not frame.ok:
                self.records.append(FrameOutputs(frame, None, frame.status, frame.error))
                continue
            try:
                check_image(frame.image, frame.index)
            except ImageError as exc:
                self.records.append(FrameOutputs(frame, None, status.BAD_IMAGE, str(exc)))
                continue
            self.good.append(len(self.records))
            self.records.append(None)
        self.images = [self.frames[i].image for i in self.good]
        self.pending = runner.start(self.images)  # type: ignore[arg-type]

    def result(self) -> list[FrameOutputs]:
        """One record per frame: its outputs, or the error it keeps or got."""
        for i, out in zip(self.good, self.runner.finish(self.images, self.pending), strict=True):
            self.records[i] = FrameOutputs(self.frames[i], out)
        return self.records  # type: ignore[return-value]


class NetworkRunner:
    """Runs ENet and LaneNet on batches of BGR frames; construct once per job (loading, compiling).

    ``horizon_fraction``: the share of LaneNet's rows, from the top, whose lane pixels are not clustered
    (the batch job passes ``PostprocConfig.horizon_fraction``, which clears the same rows afterwards).
    ``cached``: the networks' OpenVINO model-cache entries by name, where the caller has just checked
    them (``job.networks_loading``), so that they are not read and hashed again. ``placement``: where
    the networks run, where the caller has resolved it (``Placement.resolve(config)`` otherwise).
    """

    def __init__(
        self,
        config: InferenceConfig | None = None,
        *,
        horizon_fraction: float = DEFAULT_HORIZON_FRACTION,
        cached: Mapping[str, CachedModel] | None = None,
        placement: Placement | None = None,
    ) -> None:
        self.config = config = config or InferenceConfig()
        if not 0.0 <= horizon_fraction < 1.0:
            raise ConfigError(f"horizon_fraction must be in [0, 1), got {horizon_fraction}.")
        self.placement = placement or Placement.resolve(config)
        cached = cached or {}
        self.segmenter: Network = open_network(
            config.enet_weights, ENET, self.placement, config.compile, cached.get(ENET)
        )
        self.lane_detector: Network = open_network(
            config.lanenet_weights, LANENET, self.placement, config.compile, cached.get(LANENET)
        )
        self.road_class = self.enet.meta.class_index("road")
        self.horizon_rows = horizon_rows(self.lanenet.meta.preprocessing.input_size[1], horizon_fraction)
        self.cluster_lanes = LaneClustering(config, self.horizon_rows, self.placement.device)

    @property
    def enet(self) -> ModelInfo:
        return self.segmenter.info

    @property
    def lanenet(self) -> ModelInfo:
        return self.lane_detector.info

    @property
    def models(self) -> dict[str, ModelInfo]:
        """The two networks' checkpoints by name."""
        return {ENET: self.enet, LANENET: self.lanenet}

    @property
    def warnings(self) -> list[str]:
        """What the user should be told about how the networks were opened (``Network.warnings``)."""
        found = [*self.placement.warnings, *self.segmenter.warnings, *self.lane_detector.warnings]
        return list(dict.fromkeys(found))

    @property
    def device(self) -> str:
        """ "cpu" or "cuda", for reports."""
        return self.placement.device

    @property
    def batch_size(self) -> int:
        return self.placement.batch_size

    def start(self, images: Sequence[np.ndarray]) -> list[tuple[Pending, Pending]]:
        """Start both networks on BGR uint8 images, a batch at a time (``finish`` collects them)."""
        for i, image in enumerate(images):
            check_image(image, i)
        batches = [images[s : s + self.batch_size] for s in range(0, len(images), self.batch_size)]
        return [(self.segmenter.submit(b), self.lane_detector.submit(b)) for b in batches]

    def finish(
        self, images: Sequence[np.ndarray], started: list[tuple[Pending, Pending]]
    ) -> list[NetworkOutputs]:
        """Wait for ``start``'s forward passes and cluster each frame's lane pixels."""
        outputs: list[NetworkOutputs] = []
        halve = self.config.embedding_dtype == "float16"
        for n, (enet_pending, lanes_pending) in enumerate(started):
            enet, lanes = enet_pending.result(), lanes_pending.result()
            (trainids,), (binary, embedding) = enet.arrays, lanes.arrays
            batch = images[n * self.batch_size : (n + 1) * self.batch_size]
            for i, image in enumerate(batch):
                clusters = self.cluster_lanes(embedding[i], binary[i])
                outputs.append(
                    NetworkOutputs(
                        enet_trainids=trainids[i],
                        enet_road=trainids[i] == self.road_class,
                        lanenet_binary=binary[i],
                        lanenet_embedding=as_float16(embedding[i]) if halve else embedding[i],
                        lanenet_instances=clusters.instances,
                        n_lanes=clusters.n_lanes,
                        cluster_capped=clusters.capped,
                        image_size=(int(image.shape[1]), int(image.shape[0])),
                        timings=Timings(
                            enet.preprocess_ms + lanes.preprocess_ms,
                            enet.forward_ms,
                            lanes.forward_ms,
                            clusters.ms,
                        ),
                    )
                )
        return outputs

    def close(self) -> None:
        """Wait for any forward pass still in flight and release the networks (see ``Network.close``)."""
        self.segmenter.close()
        self.lane_detector.close()

    def run(self, images: Sequence[np.ndarray]) -> list[NetworkOutputs]:
        """Outputs for each BGR uint8 image (any size; resized to each network's input, never cropped).

        Raises ``ImageError`` (naming the image) if one is not an HxWx3 uint8 array; ``run_frames``
        turns such a frame into a record instead.
        """
        outputs: list[NetworkOutputs] = []
        for s in range(0, len(images), self.batch_size):
            batch = images[s : s + self.batch_size]
            outputs.extend(self.finish(batch, self.start(batch)))
        return outputs

    def submit(self, frames: Sequence[Frame]) -> PendingFrames:
        """Start the networks on a batch of ingest frames (see the module docstring)."""
        return PendingFrames(self, frames)

    def run_frames(self, frames: Sequence[Frame]) -> list[FrameOutputs]:
        """``run`` over ingest frames, one record each: bad frames keep or get their error, never a crash."""
        return self.submit(frames).result()
