"""LaneNet's lane pixels as lane instances: the pixels below the horizon, clustered by their embedding.

The one clustering call of the project (the batch job and the TuSimple evaluation), with the settings
of ``InferenceConfig`` (method, bandwidth, point cap, seed) and the horizon rows given by the caller.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from inference.config import InferenceConfig
from inference.meanshift import cluster_lane_pixels


class LaneClusters(NamedTuple):
    """One frame's lane instances (uint8, cluster id + 1), their count, whether capped, and the time taken."""

    instances: np.ndarray
    n_lanes: int
    capped: bool
    ms: float


class LaneClustering:
    """``clustering(embedding, binary)``: the lane instances of one frame (see the module docstring)."""

    def __init__(self, config: InferenceConfig, horizon_rows: int, device: str) -> None:
        self.config = config
        self.horizon_rows = horizon_rows
        # on a GPU run, cluster there too; on the CPU the mean shift runs in numpy
        self._device = {"device": device} if device == "cuda" else {}

    def __call__(self, embedding: np.ndarray, binary: np.ndarray) -> LaneClusters:
        """An empty lane mask gives zero lines and an all-zero instance map."""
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
            **self._device,
        )
        ms = 1000.0 * (time.perf_counter() - t0)
        return LaneClusters(result.instances, int(result.centers.shape[0]), bool(result.capped), ms)
