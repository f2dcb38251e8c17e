"""The batched runner: frames in; per frame ENet classes + road, LaneNet lane mask, embedding, lane instances.

Both networks are loaded once (``InferenceConfig`` says which files, device, precision, threads and
whether to ``torch.compile``), each as a ``Predictor``. Per batch: each network's forward pass, then the
lane pixels below the horizon are clustered per frame with mean shift (``inference.lanes``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from inference.checkpoints import LoadedModel, load_model
from inference.config import DEFAULT_HORIZON_FRACTION, InferenceConfig
from inference.errors import ConfigError, ImageError
from inference.hardware import Placement
from inference.lanes import LaneClustering, LaneClusters
from inference.predictor import Predictor
from inference.preprocess import check_image
from ingest.frame import Frame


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
            "enet": t.enet_ms,
            "lanenet": t.lanenet_ms,
            "cluster": t.clustering_ms,
        }


@dataclass(frozen=True, slots=True)
class FrameOutputs:
    """An ingest frame and its outputs; ``outputs`` is None exactly when ``status != "ok"`` (``error``)."""

    frame: Frame
    outputs: NetworkOutputs | None
    status: str = "ok"
    error: str = ""


class NetworkRunner:
    """Runs ENet and LaneNet on batches of BGR frames; construct once per job (loading, compiling).

    ``horizon_fraction``: the share of LaneNet's rows, from the top, whose lane pixels are not clustered
    (the batch job passes ``PostprocConfig.horizon_fraction``, which clears the same rows afterwards).
    """

    def __init__(
        self, config: InferenceConfig | None = None, *, horizon_fraction: float = DEFAULT_HORIZON_FRACTION
    ) -> None:
        self.config = config = config or InferenceConfig()
        if not 0.0 <= horizon_fraction < 1.0:
            raise ConfigError(f"horizon_fraction must be in [0, 1), got {horizon_fraction}.")
        self.placement = Placement.resolve(config)
        self.enet: LoadedModel = load_model(config.enet_weights, arch="enet")
        self.lanenet: LoadedModel = load_model(config.lanenet_weights, arch="lanenet")
        self.road_class = self.enet.meta.class_index("road")
        self.segmenter = Predictor(self.enet, self.placement, config.compile)
        self.lane_detector = Predictor(self.lanenet, self.placement, config.compile)
        self.horizon_rows = round(horizon_fraction * self.lanenet.meta.preprocessing.input_size[1])
        self.cluster_lanes = LaneClustering(config, self.horizon_rows, self.placement.device)

    @property
    def models(self) -> dict[str, LoadedModel]:
        """The two loaded checkpoints by network name."""
        return {"enet": self.enet, "lanenet": self.lanenet}

    @property
    def device(self) -> str:
        """"cpu" or "cuda", for reports."""
        return str(self.placement.device)

    @property
    def batch_size(self) -> int:
        return self.placement.batch_size

    def run(self, images: Sequence[np.ndarray]) -> list[NetworkOutputs]:
        """Outputs for each BGR uint8 image (any size; resized to each network's input, never cropped).

        Raises ``ImageError`` (naming the image) if one is not an HxWx3 uint8 array; ``run_frames``
        turns such a frame into a record instead.
        """
        for i, image in enumerate(images):
            check_image(image, i)
        outputs: list[NetworkOutputs] = []
        keep = np.float16 if self.config.embedding_dtype == "float16" else np.float32
        for start in range(0, len(images), self.batch_size):
            batch = images[start : start + self.batch_size]
            enet = self.segmenter.forward(batch)
            lanes = self.lane_detector.forward(batch)
            (trainids,), (binary, embedding) = enet.arrays, lanes.arrays
            for i, image in enumerate(batch):
                clusters: LaneClusters = self.cluster_lanes(embedding[i], binary[i])
                outputs.append(
                    NetworkOutputs(
                        enet_trainids=trainids[i],
                        enet_road=trainids[i] == self.road_class,
                        lanenet_binary=binary[i],
                        lanenet_embedding=embedding[i].astype(keep, copy=False),
                        lanenet_instances=clusters.instances,
                        n_lanes=clusters.n_lanes,
                        cluster_capped=clusters.capped,
                        image_size=(int(image.shape[1]), int(image.shape[0])),
                        timings=Timings(
                            enet.preprocess_ms + lanes.preprocess_ms, enet.forward_ms, lanes.forward_ms,
                            clusters.ms,
                        ),
                    )
                )
        return outputs

    def run_frames(self, frames: Sequence[Frame]) -> list[FrameOutputs]:
        """``run`` over ingest frames, one record each: bad frames keep or get their error, never a crash."""
        good: list[int] = []
        records: list[FrameOutputs | None] = []
        for frame in frames:
            if not frame.ok:
                records.append(FrameOutputs(frame, None, frame.status, frame.error))
                continue
            try:
                check_image(frame.image, frame.index)
            except ImageError as exc:
                records.append(FrameOutputs(frame, None, "bad_image", str(exc)))
                continue
            good.append(len(records))
            records.append(None)
        results = self.run([frames[i].image for i in good])  # type: ignore[misc]
        for i, result in zip(good, results, strict=True):
            records[i] = FrameOutputs(frames[i], result)
        return records  # type: ignore[return-value]
