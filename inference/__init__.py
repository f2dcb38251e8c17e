"""ENet and LaneNet: checkpoints, models, runtimes, the batched runner and lane clustering.

- ``inference.config.InferenceConfig``: how the networks run (device, runtime, precision, threads...).
- ``inference.runner.NetworkRunner``: both networks on a job's frames (``submit`` / ``run_frames``).
- ``inference.runtimes.open_network``: one network on its runtime (OpenVINO or torch), the one way a
  model runs; ``inference.model_cache`` keeps the OpenVINO models built from checkpoints.
- ``inference.checkpoints.load_model``: read a checkpoint (untrusted: ``weights_only``), with
  ``inference.meta`` (what it holds) and ``inference.models`` (the torch modules).
- ``inference.lanes`` / ``inference.meanshift``: lane clustering.

Only the light names are imported here: a CPU job on the OpenVINO runtime never imports torch once
its networks are built, which keeps its networks ready about a second after its start
(benchmarks/RESULTS.md).
"""

from inference.config import InferenceConfig
from inference.errors import CheckpointError, ConfigError, ImageError, InferenceError

__all__ = ["CheckpointError", "ConfigError", "ImageError", "InferenceConfig", "InferenceError"]
