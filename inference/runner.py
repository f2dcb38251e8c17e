"""The batched runner: frames in; per frame ENet classes + road, LaneNet lane mask, embedding, lane instances.

Both networks are loaded once (``InferenceConfig`` says which files, device, precision, threads and
whether to ``torch.compile``). Per batch: one resize per frame and network, one normalised tensor
per network, one forward pass each under ``torch.inference_mode``, argmax on the device, then the
lane pixels below the horizon are clustered per frame with mean shift (``inference.meanshift``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from inference.checkpoints import LoadedModel, load_model
from inference.config import InferenceConfig
from inference.errors import ConfigError, ImageError
from inference.hardware import resolve_device, resolve_half, set_threads
from inference.meanshift import cluster_lane_pixels
from inference.preprocess import check_image, normalise, resize_batch
from ingest.frame import Frame

ROAD_CLASS = 0  # Cityscapes train id of "road"


@dataclass(frozen=True, slots=True)
class Timings:
    """Milliseconds per frame: each batch's time shared equally by its frames (clustering is per frame)."""

    preprocess_ms: float
    enet_ms: float
    lanenet_ms: float
    clustering_ms: float


class LaneClusters(NamedTuple):
    """One frame's lane instances (uint8, cluster id + 1), their count, whether capped, and the time taken."""

    instances: np.ndarray
    n_lanes: int
    capped: bool
    ms: float


@dataclass(frozen=True, slots=True)
class NetworkOutputs:
    """What the two networks say about one frame, at their own input sizes.

    - ``enet_trainids``: (512, 1024) uint8 Cityscapes train ids (argmax of the 19 logits);
      ``enet_road``: the same size, bool, train id == 0 (road).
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


def class_map(logits: torch.Tensor) -> torch.Tensor:
    """Argmax over the class axis as uint8 (first maximum on ties).

    ``max(dim=1).indices`` rather than ``argmax(dim=1)``: same result, but ~4x faster on the CPU for
    ENet's (N, 19, 512, 1024) logits (argmax over a non-innermost axis takes a slow path).
    """
    return logits.max(dim=1).indices.to(torch.uint8)


class SegmentationPredictor(nn.Module):
    """ENet with the argmax folded in, so a compiled graph never writes the full-size logits out."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return class_map(self.net(x))


class LanePredictor(nn.Module):
    """LaneNet returning the binary argmax (uint8) and the embedding (float32)."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        binary, embedding = self.net(x)
        return class_map(binary), embedding.float()


class NetworkRunner:
    """Runs ENet and LaneNet on batches of BGR frames; construct once per job (loading, compiling)."""

    def __init__(self, config: InferenceConfig | None = None) -> None:
        self.config = config = config or InferenceConfig()
        self.torch_device = resolve_device(config.device)
        self.device = str(self.torch_device)  # "cpu" or "cuda", for reports
        self.half = resolve_half(config.half, self.torch_device)
        self.threads = set_threads(config.threads)
        self.batch_size = config.batch_size or (8 if self.torch_device.type == "cuda" else 1)
        self.enet: LoadedModel = load_model(config.enet_weights, arch="enet")
        self.lanenet: LoadedModel = load_model(config.lanenet_weights, arch="lanenet")
        self.checkpoints = {"enet": self.enet.path, "lanenet": self.lanenet.path}
        self.dtype = torch.float16 if self.half else torch.float32
        self._segment = self._prepare(SegmentationPredictor(self.enet.model))
        self._lanes = self._prepare(LanePredictor(self.lanenet.model))
        self.horizon_rows = round(config.horizon_fraction * self.lanenet.meta.preprocessing.input_size[1])
        if config.compile:
            self._warm_up()

    def _prepare(self, module: nn.Module) -> Callable[..., object]:
        module = module.to(self.torch_device, self.dtype).eval()
        return torch.compile(module, dynamic=False) if self.config.compile else module

    def _warm_up(self) -> None:
        """Compile both graphs now, on a dummy full batch, so a job pays it once and up front."""
        dummy = [np.zeros((8, 8, 3), dtype=np.uint8)] * self.batch_size
        try:
            self._forward(dummy)
        except Exception as exc:  # inductor reports a missing compiler etc. as many exception types
            first = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__
            raise ConfigError(f"torch.compile failed ({first}); run with compile=False.") from None

    def _sync(self) -> None:
        if self.torch_device.type == "cuda":
            torch.cuda.synchronize(self.torch_device)

    def _forward(
        self, images: Sequence[np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[float]]:
        """(trainids, binary, embeddings, [preprocess, enet, lanenet] ms per frame) for one batch."""
        n = len(images)
        pad = self.batch_size - n if self.config.compile else 0
        t0 = time.perf_counter()
        enet_in = resize_batch(images, self.enet.meta.preprocessing.input_size)
        lane_in = resize_batch(images, self.lanenet.meta.preprocessing.input_size)
        if pad > 0:  # a compiled graph is specialised to the batch size: pad rather than recompile
            enet_in = np.concatenate([enet_in, np.zeros((pad, *enet_in.shape[1:]), np.uint8)])
            lane_in = np.concatenate([lane_in, np.zeros((pad, *lane_in.shape[1:]), np.uint8)])
        with torch.inference_mode():
            x_enet = normalise(enet_in, self.enet.meta.preprocessing, self.torch_device, self.dtype)
            x_lane = normalise(lane_in, self.lanenet.meta.preprocessing, self.torch_device, self.dtype)
            self._sync()
            t1 = time.perf_counter()
            trainids = self._segment(x_enet)[:n].cpu().numpy()
            t2 = time.perf_counter()
            binary, embedding = self._lanes(x_lane)
            binary, embedding = binary[:n].cpu().numpy(), embedding[:n].cpu().numpy()
            t3 = time.perf_counter()
        per_frame = [1000.0 * dt / n for dt in (t1 - t0, t2 - t1, t3 - t2)]
        return trainids, binary, embedding, per_frame

    def cluster_lanes(self, embedding: np.ndarray, binary: np.ndarray) -> LaneClusters:
        """Lane instances of one frame: LaneNet's lane pixels below the horizon, clustered by embedding.

        An empty lane mask gives zero lines and an all-zero instance map.
        """
        t0 = time.perf_counter()
        mask = binary == 1
        mask[: self.horizon_rows] = False
        result = cluster_lane_pixels(
            embedding,
            mask,
            bandwidth=self.config.bandwidth,
            method=self.config.clustering,
            max_points=self.config.max_cluster_points,
            seed=self.config.seed,
            # on a GPU run, cluster there too; on the CPU the mean shift's own default applies
            **({"device": self.torch_device} if self.torch_device.type == "cuda" else {}),
        )
        ms = 1000.0 * (time.perf_counter() - t0)
        return LaneClusters(result.instances, int(result.centers.shape[0]), bool(result.capped), ms)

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
            trainids, binary, embedding, (pre_ms, enet_ms, lane_ms) = self._forward(batch)
            for i, image in enumerate(batch):
                instances, n_lanes, capped, cluster_ms = self.cluster_lanes(embedding[i], binary[i])
                outputs.append(
                    NetworkOutputs(
                        enet_trainids=trainids[i],
                        enet_road=trainids[i] == ROAD_CLASS,
                        lanenet_binary=binary[i],
                        lanenet_embedding=embedding[i].astype(keep, copy=False),
                        lanenet_instances=instances,
                        n_lanes=n_lanes,
                        cluster_capped=capped,
                        image_size=(int(image.shape[1]), int(image.shape[0])),
                        timings=Timings(pre_ms, enet_ms, lane_ms, cluster_ms),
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
