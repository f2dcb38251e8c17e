"""Settings of the inference stage, in one frozen dataclass with documented defaults."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from inference.errors import ConfigError

DEVICES = ("cpu", "cuda", "auto")
RUNTIMES = ("auto", "openvino", "torch")
PRECISIONS = ("fp32", "bf16", "fp16")
CLUSTERING = ("fast", "sklearn")
EMBEDDING_DTYPES = ("float16", "float32")


def shared_models_dir() -> Path:
    """The shared checkpoints: ``$ROADCONF_SHARED/models``, else ``../shared/models`` beside the project."""
    env = os.environ.get("ROADCONF_SHARED")
    root = Path(env) if env else Path(__file__).resolve().parents[2] / "shared"
    return root / "models"


DEFAULT_HORIZON_FRACTION = 50 / 256
"""The original LaneNet code zeroes rows 0-49 of 256 before clustering: lines converge there and the top
is sky. The default of ``PostprocConfig.horizon_fraction``, the one setting of the horizon."""

DEMO_WEIGHTS_DIR = Path(__file__).resolve().parent / "demo_weights"
"""The project's own small demo checkpoints, trained on the synthetic generator (see its README)."""
DEMO_ENET = DEMO_WEIGHTS_DIR / "enet_demo.pth"
DEMO_LANENET = DEMO_WEIGHTS_DIR / "lanenet_demo.pth"
#: Environment variables that name the checkpoints once, for every job that gives none on its command line.
WEIGHTS_ENV = {"enet_weights": "ROADCONF_ENET_WEIGHTS", "lanenet_weights": "ROADCONF_LANENET_WEIGHTS"}


@dataclass(frozen=True, slots=True)
class InferenceConfig:
    """How to run the two networks on frame batches.

    - ``enet_weights`` / ``lanenet_weights``: checkpoint files, in any format ``load_model`` reads
      (default: the demo checkpoints of ``inference/demo_weights``; pass the public ones for real drives).
    - ``device``: ``"cpu"``, ``"cuda"`` or ``"auto"`` (CUDA when available, else CPU).
    - ``runtime``: what runs the networks: ``"openvino"`` (the CPU runtime: 2-3x torch's speed
      here, its model built once per checkpoint and cached on disk), ``"torch"`` (the reference, eager
      or compiled; the CUDA runtime) or ``"auto"`` (OpenVINO on the CPU, torch on CUDA, torch when
      ``compile`` is asked for).
    - ``precision``: ``"fp32"`` (exact: the stored masks are the originals'), ``"bf16"`` (fast: the
      CPU's AMX units, masks >= 99.5 % the same) or ``"fp16"`` (CUDA only).
    - ``threads``: CPU threads of the networks; ``None`` = every core this process may use.
    - ``compile``: wrap both networks in ``torch.compile`` (torch runtime; compiled at construction).
    - ``batch_size``: frames per submission to the networks, and per batch the job decodes;
      ``None`` = 1 for torch on the CPU, where bigger batches push ENet's activations out of the
      caches, 8 on CUDA, and for OpenVINO its number of streams (frames in flight, one per core pair,
      two at least with two cores).
    - ``clustering``: ``"fast"`` (vectorised mean shift) or ``"sklearn"`` (the reference).
    - ``bandwidth``: mean-shift bandwidth in embedding units (the original: 1.5).
    - ``max_cluster_points``: cap on lane pixels clustered per frame (a sample; the rest go to the
      nearest mode), so a pathological frame stays bounded; ``None`` = no cap.
    - ``embedding_dtype``: dtype of the embedding kept in the outputs (float16 halves the memory and
      stays within 2e-3 of float32 on these embeddings; clustering always sees the network's values).
    - ``seed``: seed of the sampling under the cap.
    """

    enet_weights: Path | str = DEMO_ENET
    lanenet_weights: Path | str = DEMO_LANENET
    device: str = "auto"
    runtime: str = "auto"
    precision: str = "fp32"
    threads: int | None = None
    compile: bool = False
    batch_size: int | None = None
    clustering: str = "fast"
    bandwidth: float = 1.5
    max_cluster_points: int | None = 20000
    embedding_dtype: str = "float16"
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "enet_weights", Path(self.enet_weights))
        object.__setattr__(self, "lanenet_weights", Path(self.lanenet_weights))
        if self.device not in DEVICES:
            raise ConfigError(f"device must be one of {', '.join(DEVICES)}, got {self.device!r}.")
        if self.runtime not in RUNTIMES:
            raise ConfigError(f"runtime must be one of {', '.join(RUNTIMES)}, got {self.runtime!r}.")
        if self.precision not in PRECISIONS:
            raise ConfigError(f"precision must be one of {', '.join(PRECISIONS)}, got {self.precision!r}.")
        if self.compile and self.runtime == "openvino":
            raise ConfigError("compile is torch.compile, for the torch runtime; openvino compiles anyway.")
        if self.threads is not None and self.threads < 1:
            raise ConfigError(f"threads must be at least 1 (or None for all cores), got {self.threads}.")
        if self.batch_size is not None and self.batch_size < 1:
            raise ConfigError(f"batch_size must be at least 1, got {self.batch_size}.")
        if self.clustering not in CLUSTERING:
            raise ConfigError(f"clustering must be one of {', '.join(CLUSTERING)}, got {self.clustering!r}.")
        if not self.bandwidth > 0:
            raise ConfigError(f"bandwidth must be positive, got {self.bandwidth}.")
        if self.max_cluster_points is not None and self.max_cluster_points < 1:
            raise ConfigError(
                f"max_cluster_points must be at least 1 (or None), got {self.max_cluster_points}."
            )
        if self.embedding_dtype not in EMBEDDING_DTYPES:
            raise ConfigError(f"embedding_dtype must be one of {', '.join(EMBEDDING_DTYPES)}.")
