"""Settings of the inference stage, in one frozen dataclass with documented defaults, each declared once
(``common.settings``)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

from common.settings import from_env, named, setting
from inference.errors import ConfigError

Device = Literal["auto", "cpu", "cuda"]
Runtime = Literal["auto", "openvino", "torch"]
Precision = Literal["fp32", "bf16", "fp16"]
Clustering = Literal["fast", "sklearn"]
EmbeddingDtype = Literal["float16", "float32"]
DEVICES: tuple[str, ...] = get_args(Device)
RUNTIMES: tuple[str, ...] = get_args(Runtime)
PRECISIONS: tuple[str, ...] = get_args(Precision)
CLUSTERING: tuple[str, ...] = get_args(Clustering)
EMBEDDING_DTYPES: tuple[str, ...] = get_args(EmbeddingDtype)


def shared_models_dir() -> Path:
    """The shared checkpoints: ``$ROADCONF_SHARED/models``, else ``../shared/models`` beside the project."""
    env = os.environ.get("ROADCONF_SHARED")
    root = Path(env) if env else Path(__file__).resolve().parents[2] / "shared"
    return root / "models"


DEMO_WEIGHTS_DIR = Path(__file__).resolve().parent / "demo_weights"
"""The project's own small demo checkpoints, trained on the synthetic generator (see its README)."""
DEMO_ENET = DEMO_WEIGHTS_DIR / "enet_demo.pth"
DEMO_LANENET = DEMO_WEIGHTS_DIR / "lanenet_demo.pth"
#: Environment variables that name the checkpoints once, for every job that names none (the command
#: line's and the Python API's alike: the dataclass reads them).
WEIGHTS_ENV = {"enet_weights": "ROADCONF_ENET_WEIGHTS", "lanenet_weights": "ROADCONF_LANENET_WEIGHTS"}


def naming_weights_env(message: str, config: InferenceConfig) -> str:
    """``message`` (about a checkpoint) with what named the checkpoint: the environment variable, where
    one did (``WEIGHTS_ENV``: a bad ``$ROADCONF_ENET_WEIGHTS`` is found where it is set), else its flag."""
    flags = {"enet_weights": "--enet-weights", "lanenet_weights": "--lanenet-weights"}
    named = []
    for field, variable in WEIGHTS_ENV.items():
        value, path = os.environ.get(variable), str(getattr(config, field))
        if path not in message and f"checkpoint {Path(path).name}" not in message:
            continue
        if value and Path(value) == Path(path):
            named.append(f"the checkpoint ${variable} names: correct or unset it")
        else:
            named.append(f"given as {flags[field]}")
    if len(named) == 2 and "weights were expected" in message:  # the same file for both: the one it is not
        named = [
            n
            for n, arch in zip(named, ("ENet", "LaneNet"), strict=True)
            if f"{arch} weights were expected" in message
        ]
    return f"{message.rstrip('.')} ({'; '.join(named)})." if named else message


#: The most frames one batch may hold: a batch's frames are all in memory at once, several batches
#: deep (decoded ahead, in the networks, collected), so a bigger one buys no speed and can fill a
#: machine's memory (``benchmarks/RESULTS.md``: memory by batch size).
MAX_BATCH_SIZE = 256


@dataclass(frozen=True, slots=True)
class InferenceConfig:
    """How to run the two networks on frame batches.

    - ``enet_weights`` / ``lanenet_weights``: checkpoint files, in any format ``load_model`` reads
      (default: ``$ROADCONF_ENET_WEIGHTS`` / ``$ROADCONF_LANENET_WEIGHTS``, else the demo checkpoints
      of ``inference/demo_weights``; pass the public ones for real drives).
    - ``device``: ``"cpu"``, ``"cuda"`` or ``"auto"`` (CUDA when available, else CPU).
    - ``runtime``: what runs the networks: ``"openvino"`` (the CPU runtime: 2-3x torch's speed
      here, its model built once per checkpoint and cached on disk), ``"torch"`` (the reference, eager
      or compiled; the CUDA runtime) or ``"auto"`` (OpenVINO on the CPU, torch on CUDA, torch when
      ``compile`` is asked for).
    - ``precision``: ``"fp32"`` (exact: the stored masks are the originals'), ``"bf16"`` (fast: the
      CPU's AMX units, masks nearly all the same: benchmarks/RESULTS.md) or ``"fp16"`` (CUDA only).
    - ``threads``: CPU threads of the networks; ``None`` = every core this process may use.
    - ``compile``: wrap both networks in ``torch.compile`` (torch runtime; compiled at construction).
    - ``batch_size``: frames per submission to the networks, and per batch the job decodes;
      ``None`` = 1 for torch on the CPU, where bigger batches push ENet's activations out of the
      caches, 8 on CUDA, and for OpenVINO its number of streams (frames in flight, one per core pair,
      two at least with two cores); at most ``MAX_BATCH_SIZE``.
    - ``clustering``: ``"fast"`` (vectorised mean shift) or ``"sklearn"`` (the reference).
    - ``bandwidth``: mean-shift bandwidth in embedding units (the original: 1.5).
    - ``max_cluster_points``: cap on lane pixels clustered per frame (a sample; the rest go to the
      nearest mode), so a pathological frame stays bounded; ``None`` = no cap.
    - ``embedding_dtype``: dtype of the embedding kept in the outputs (float16 halves the memory and
      stays within 2e-3 of float32 on these embeddings; clustering always sees the network's values).
    - ``seed``: seed of the sampling under the cap.
    """

    enet_weights: Path = setting(
        default_factory=from_env(WEIGHTS_ENV["enet_weights"], DEMO_ENET),
        flag="--enet-weights",
        metavar="PTH",
        env=WEIGHTS_ENV["enet_weights"],
        default_text="the demo checkpoint trained on synthetic drives",
        output=False,  # its sha256 is in the fingerprint: a checkpoint moved is the same one
        help="ENet checkpoint: torch_semantic_segmentation's Cityscapes layout or ours; for real drives the "
        "public one, e.g. ../shared/models/enet_cityscapes.pth",
    )
    lanenet_weights: Path = setting(
        default_factory=from_env(WEIGHTS_ENV["lanenet_weights"], DEMO_LANENET),
        flag="--lanenet-weights",
        metavar="PTH",
        env=WEIGHTS_ENV["lanenet_weights"],
        default_text="the demo checkpoint",
        output=False,
        help="LaneNet checkpoint: LaneNet-PyTorch's layout or ours, e.g. "
        "../shared/models/lanenet_tusimple.pth",
    )
    # device and runtime as asked ("auto") change no output by themselves: the fingerprint's device
    # part holds what they resolved to
    device: Device = setting(
        "auto",
        flag="--device",
        output=False,
        help="where the networks run: auto (CUDA when there is one, else the CPU), cpu or cuda",
    )
    runtime: Runtime = setting(
        "auto",
        flag="--runtime",
        output=False,
        help="what runs the networks: openvino (the CPU runtime, its model built once per checkpoint and "
        "cached), torch (the reference; the CUDA runtime) or auto",
    )
    precision: Precision = setting(
        "fp32",
        flag="--precision",
        help="fp32: exact, the stored masks are the original implementations'; bf16: fast, on the CPU's AMX "
        "units, masks nearly all the same (benchmarks/RESULTS.md); fp16: CUDA only",
    )
    threads: int | None = setting(
        None,
        flag="--threads",
        metavar="N",
        output=False,
        help="CPU threads for the networks (default: every core)",
    )
    compile: bool = setting(
        False,
        flag="--compile",
        help="torch.compile both networks (torch runtime): a slower start, faster frames on long drives",
    )
    batch_size: int | None = setting(
        None,
        flag="--batch-size",
        metavar="N",
        output=False,  # frames go through the networks one request each: the outputs are the same
        help="frames per submission to the networks, at most "
        f"{MAX_BATCH_SIZE} (default: OpenVINO's streams on the CPU, 8 on CUDA)",
    )
    clustering: Clustering = setting(
        "fast", flag="--clustering", help="lane mean shift: our vectorised one or scikit-learn's reference"
    )
    bandwidth: float = 1.5
    max_cluster_points: int | None = 20000
    embedding_dtype: EmbeddingDtype = "float16"
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "enet_weights", Path(self.enet_weights))
        object.__setattr__(self, "lanenet_weights", Path(self.lanenet_weights))
        for name, allowed in (
            ("device", DEVICES),
            ("runtime", RUNTIMES),
            ("precision", PRECISIONS),
            ("clustering", CLUSTERING),
            ("embedding_dtype", EMBEDDING_DTYPES),
        ):
            value = getattr(self, name)
            if value not in allowed:
                raise named(ConfigError(f"{name} must be one of {', '.join(allowed)}, got {value!r}."), name)
        if self.compile and self.runtime == "openvino":
            message = "compile is torch.compile, for the torch runtime; openvino compiles anyway."
            raise named(ConfigError(message), "compile")
        if self.threads is not None and self.threads < 1:
            raise named(ConfigError(f"threads must be at least 1, got {self.threads}."), "threads")
        if self.batch_size is not None and not 1 <= self.batch_size <= MAX_BATCH_SIZE:
            why = "the frames of a batch are all in memory"
            message = f"batch_size must be from 1 to {MAX_BATCH_SIZE} ({why}), got {self.batch_size}."
            raise named(ConfigError(message), "batch_size")
        if not self.bandwidth > 0:
            raise named(ConfigError(f"bandwidth must be positive, got {self.bandwidth}."), "bandwidth")
        if self.max_cluster_points is not None and self.max_cluster_points < 1:
            message = f"max_cluster_points must be at least 1 (or None), got {self.max_cluster_points}."
            raise named(ConfigError(message), "max_cluster_points")
