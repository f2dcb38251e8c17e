"""The batch of training step ``k``: a pure function of (seed, k), so that a resumed run sees the same data.

Samples are taken epoch by epoch in a seeded permutation (every sample once per epoch); each
sample's augmentation draws from a generator seeded with (seed, step). Nothing here touches a
global random state, so the batches are the same in this process or in DataLoader workers, and the
same after a resume. A batch is uint8 (the normalisation happens on the device, as the runner's):
``image`` (N, H, W, 3) BGR and ``label`` (N, H, W).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import torch
from torch.utils.data import Dataset

from inference.meta import ENET
from training import augment
from training.config import TrainConfig
from training.errors import TrainError
from training.sources import LANES, SEGMENTATION, Source

_ORDER, _AUGMENT = 0, 1  # salts of the two seeded streams


class StepBatches(Dataset):
    """``batches[k]`` is the batch of step ``k`` (``len`` = the run's steps)."""

    def __init__(self, source: Source, config: TrainConfig) -> None:
        if len(source) == 0:
            raise TrainError(f"{source.describe()} holds no samples.")
        expected = SEGMENTATION if config.task == ENET else LANES
        if source.kind != expected:
            raise TrainError(
                f"{config.task} trains on {expected} samples, but {source.describe()} holds {source.kind}."
            )
        self.source = source
        self.config = config

    def __len__(self) -> int:
        return self.config.steps

    @lru_cache(maxsize=4)  # noqa: B019 - a handful of epochs, one batch set per run
    def _permutation(self, epoch: int) -> np.ndarray:
        return np.random.default_rng([self.config.seed, _ORDER, epoch]).permutation(len(self.source))

    def indices(self, step: int) -> list[int]:
        """The sample numbers of step ``step``: places ``step * N .. step * N + N - 1`` of the epochs."""
        n, size = len(self.source), self.config.batch_size
        return [int(self._permutation(g // n)[g % n]) for g in range(step * size, (step + 1) * size)]

    def sample(self, index: int, rng: np.random.Generator, step: int) -> tuple[np.ndarray, np.ndarray]:
        """One augmented (image, label) of this run's kind."""
        c = self.config
        size = c.network_size
        image, label = self.source.load(index, size)
        if c.task == ENET:
            crop = augment.crop_size_at(step, c.steps, c.crop_min, c.crop_max, c.crop_stages)
            matrix = augment.random_affine(rng, size, (crop, crop), c.scale_range, c.rotation_deg)
            image, label = augment.warp_pair(image, label, matrix, (crop, crop), augment.IGNORE)
            image = augment.colour_jitter(rng, image, c.brightness, c.contrast, c.saturation, c.hue_deg)
        else:
            matrix = augment.random_affine(rng, size, size, c.lane_scale_range, c.lane_rotation_deg)
            image, label = augment.warp_pair(image, label, matrix, size, 0)
            image = augment.dim(rng, image, c.dim_range)
        return image, label

    def __getitem__(self, step: int) -> dict[str, torch.Tensor]:
        if not 0 <= step < self.config.steps:
            raise IndexError(step)
        rng = np.random.default_rng([self.config.seed, _AUGMENT, step])
        pairs = [self.sample(i, rng, step) for i in self.indices(step)]
        return {
            "image": torch.from_numpy(np.stack([p[0] for p in pairs])),
            "label": torch.from_numpy(np.stack([p[1] for p in pairs])),
        }
