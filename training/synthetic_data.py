"""Training samples from the procedural road-scene generator (``synthetic``), for the demo checkpoints.

Each sample is ``random_scene(seed)`` rendered at ``render_size`` and then taken through the path a
recorded frame takes in the batch job: optionally mosaicked to ``bayer_rggb8`` and demosaiced as
ingest decodes it, then resized to the network size with ``cv2.INTER_LINEAR`` as the runner does (the
labels nearest-neighbour). A pool is rendered once and held in memory; both networks train on it:
ENet on its Cityscapes train-id map (255 where nothing is labelled), LaneNet on its lane instances,
drawn thick enough (``truth_line_px_720``) to survive the resize.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass, replace

import cv2
import numpy as np

from ingest.encodings import RAW_ENCODINGS
from synthetic import DEFAULT_CONFIG, SyntheticConfig, bayer_mosaic, random_scene, render_frame
from training.sources import LANES, SEGMENTATION, resize_label, resize_pair

BAYER = "bayer_rggb8"


def camera_path(bgr: np.ndarray, bayer: bool) -> np.ndarray:
    """What ingest hands on for a frame the camera sent as ``bayer_rggb8`` (or the frame itself)."""
    if not bayer:
        return bgr
    return cv2.cvtColor(bayer_mosaic(bgr, "rggb"), RAW_ENCODINGS[BAYER].to_bgr)


@dataclass(frozen=True)
class SyntheticPool:
    """Rendered samples at one size: BGR images, train-id maps and lane instances, with their seeds."""

    images: np.ndarray
    classes: np.ndarray
    instances: np.ndarray
    seeds: tuple[int, ...]
    render_size: tuple[int, int]

    def __len__(self) -> int:
        return len(self.seeds)

    @property
    def size(self) -> tuple[int, int]:
        return int(self.images.shape[2]), int(self.images.shape[1])

    def fingerprint(self) -> str:
        """sha256 of the pixels and labels: equal exactly when a re-rendered pool is the same data
        (it changes when the generator draws scenes differently)."""
        digest = hashlib.sha256()
        for array in (self.images, self.classes, self.instances):
            digest.update(np.ascontiguousarray(array).tobytes())
        return digest.hexdigest()


def render_pool(
    count: int,
    first_seed: int,
    render_size: tuple[int, int],
    out_size: tuple[int, int],
    *,
    truth_line_px_720: float = 17.0,
    bayer: bool = True,
    config: SyntheticConfig = DEFAULT_CONFIG,
    progress: Callable[[int], None] | None = None,
) -> SyntheticPool:
    """``random_scene(first_seed + i)`` for ``i < count``, drawn at ``render_size``, kept at ``out_size``."""
    config = replace(config, truth_line_px_720=truth_line_px_720)
    width, height = out_size
    images = np.empty((count, height, width, 3), np.uint8)
    classes = np.empty((count, height, width), np.uint8)
    instances = np.empty((count, height, width), np.uint8)
    for i in range(count):
        frame = render_frame(random_scene(first_seed + i, config), render_size, config)
        images[i], classes[i] = resize_pair(camera_path(frame.bgr, bayer), frame.class_map, out_size)
        instances[i] = resize_label(frame.lane_instances, out_size)
        if progress is not None:
            progress(i)
    seeds = tuple(range(first_seed, first_seed + count))
    return SyntheticPool(images, classes, instances, seeds, tuple(render_size))


class _PoolSource:
    kind = ""

    def __init__(self, pool: SyntheticPool) -> None:
        self.pool = pool

    def __len__(self) -> int:
        return len(self.pool)

    def describe(self) -> str:
        p = self.pool
        return (
            f"{len(p)} synthetic scenes (random_scene {p.seeds[0]}..{p.seeds[-1]}) rendered at "
            f"{p.render_size[0]}x{p.render_size[1]}"
        )


class SyntheticSegmentation(_PoolSource):
    """A pool's images with their Cityscapes train ids."""

    kind = SEGMENTATION

    def load(self, index: int, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        return resize_pair(self.pool.images[index], self.pool.classes[index], size)

    def label_map(self, index: int, size: tuple[int, int]) -> np.ndarray:
        return resize_label(self.pool.classes[index], size)


class SyntheticLanes(_PoolSource):
    """A pool's images with their lane instances."""

    kind = LANES

    def load(self, index: int, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        return resize_pair(self.pool.images[index], self.pool.instances[index], size)
