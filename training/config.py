"""Settings of training, in one frozen dataclass with documented defaults."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

from inference.meta import ENET, LANENET
from training.errors import TrainError

TASKS = (ENET, LANENET)
DEVICES = ("cpu", "cuda", "auto")
WEIGHT_DTYPES = ("float32", "float16")
#: The network input (width, height) each task writes into its checkpoint unless told otherwise:
#: the sizes the public checkpoints were trained at.
DEFAULT_INPUT_SIZE = {ENET: (1024, 512), LANENET: (512, 256)}
#: Settings that may differ between a run and its resumption: where things are and how fast they run
#: (``init_weights`` only matters at step 0; a moved dataset folder is the same data).
RESUMABLE_CHANGES = frozenset(
    {
        "device",
        "threads",
        "workers",
        "checkpoint_every",
        "progress",
        "resume",
        "out_dir",
        "data",
        "init_weights",
    }
)


def _pair(value: object, name: str, kind: type) -> tuple:
    try:
        a, b = value  # type: ignore[misc]
        return kind(a), kind(b)
    except (TypeError, ValueError):
        raise TrainError(f"{name} must be a pair of numbers, got {value!r}.") from None


@dataclass(frozen=True, slots=True)
class TrainConfig:
    """How one network is trained.

    The run:
    - ``task``: ``"enet"`` (Cityscapes-layout folder) or ``"lanenet"`` (TuSimple-layout folder).
    - ``data``: the dataset folder (``None`` when the samples are handed to ``train`` directly, as the
      demo does); ``split``: the Cityscapes split trained on (``train``).
    - ``out_dir``: where the training state (``train_state.pt``), the final checkpoint
      (``enet.pth`` / ``lanenet.pth``, ``roadconf/v1``) and ``training.json`` go.
    - ``steps``: optimiser steps in all; ``batch_size``: samples per step.
    - ``lr``, ``weight_decay``: Adam, as the ENet paper (5e-4, 2e-4); the rate decays as
      ``lr * (1 - step / steps) ** lr_power`` (the "poly" schedule).
    - ``seed``: every random choice (sample order, augmentation, initialisation, dropout) follows it.
    - ``device``: ``"cpu"``, ``"cuda"`` or ``"auto"``; ``threads``: torch CPU threads (``None`` = all
      cores this process may use); ``workers``: DataLoader worker processes preparing batches
      (0 = in this process; the batches are the same either way).
    - ``checkpoint_every``: write the training state (model, optimiser, schedule, RNG states, step)
      every this many steps and at the end; ``resume``: continue from ``out_dir``'s state (refused
      when a setting that changes the result differs). A new run refuses an ``out_dir`` that already
      holds a state.
    - ``input_size``: (width, height) the checkpoint tells the runner to resize frames to; ``None`` =
      1024x512 for ENet, 512x256 for LaneNet (the public checkpoints' sizes). Training images are first
      resized to it.
    - ``init_weights``: start from this checkpoint (any format ``load_model`` reads, same task; ENet
      with the 19 classes), e.g. the public one when retraining on another camera: its layout, classes
      and normalisation are kept, the input size is ``input_size``'s; ``None`` = from scratch.
    - ``weights_dtype``: dtype of the weights in the final checkpoint (``float16`` halves its size;
      they are read back as float32).
    - ``progress``: a tqdm bar with the losses.
    - ``flush_denormal``: flush subnormal floats to zero on the CPU while training (they make x86 CPUs
      many times slower; restored to torch's default afterwards).

    ENet (the ENet paper's training, with the seed paper's augmentation):
    - ``crop_min``, ``crop_max``, ``crop_stages``: square crops grow from ``crop_min`` to ``crop_max``
      in ``crop_stages`` equal stages of the run (256 to 784 as the paper); a crop larger than the
      scaled image is padded, its label with 255 (ignored).
    - ``scale_range``, ``rotation_deg``: random scaling factor and rotation (uniform in +-degrees).
    - ``brightness``, ``contrast``, ``saturation``: colour jitter, factors uniform in ``1 +- value``;
      ``hue_deg``: hue shift uniform in +- degrees.
    - ``class_weighting``: weigh the cross-entropy by ``1 / ln(c + p_class)`` (``c =
      class_weight_c`` = 1.02), ``p_class`` being each class's share of the labelled pixels in
      ``class_weight_images`` images spread over the data set.

    LaneNet (Neven et al. 2018):
    - ``lane_scale_range``, ``lane_rotation_deg``: random resizing and rotation about the centre;
      ``dim_range``: brightness factor (dimming) uniform in this range.
    - ``lane_thickness_720``: thickness of the lane lines drawn from the label polylines, in pixels at
      720 rows, scaled to the input height (TuSimple's LaneNet masks: 5 px at 1280x720).
    - ``delta_v``, ``delta_d``: the discriminative loss's pull and push margins (0.5 and 3.0, the
      LaneNet paper's); ``var_weight``, ``dist_weight``, ``reg_weight``: its terms' weights (1, 1,
      0.001, De Brabandere et al. 2017).
    - ``binary_weight``, ``embedding_weight``: weights of the dice loss and the discriminative loss
      in the total; ``dice_smooth``: the dice loss's smoothing count.
    """

    task: str = ENET
    data: Path | None = None
    split: str = "train"
    out_dir: Path = Path("train_out")
    steps: int = 20000
    batch_size: int = 8
    lr: float = 5e-4
    weight_decay: float = 2e-4
    lr_power: float = 0.9
    seed: int = 0
    device: str = "auto"
    threads: int | None = None
    workers: int = 0
    checkpoint_every: int = 500
    resume: bool = False
    input_size: tuple[int, int] | None = None
    init_weights: Path | None = None
    weights_dtype: str = "float32"
    progress: bool = True
    flush_denormal: bool = True
    # ENet
    crop_min: int = 256
    crop_max: int = 784
    crop_stages: int = 5
    scale_range: tuple[float, float] = (0.5, 2.0)
    rotation_deg: float = 10.0
    brightness: float = 0.25
    contrast: float = 0.25
    saturation: float = 0.25
    hue_deg: float = 5.0
    class_weighting: bool = True
    class_weight_c: float = 1.02
    class_weight_images: int = 100
    # LaneNet
    lane_scale_range: tuple[float, float] = (0.9, 1.1)
    lane_rotation_deg: float = 5.0
    dim_range: tuple[float, float] = (0.6, 1.0)
    lane_thickness_720: float = 5.0
    delta_v: float = 0.5
    delta_d: float = 3.0
    var_weight: float = 1.0
    dist_weight: float = 1.0
    reg_weight: float = 0.001
    binary_weight: float = 1.0
    embedding_weight: float = 1.0
    dice_smooth: float = 1.0

    def __post_init__(self) -> None:
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        if self.task not in TASKS:
            raise TrainError(f"task must be one of {', '.join(TASKS)}, got {self.task!r}.")
        if self.device not in DEVICES:
            raise TrainError(f"device must be one of {', '.join(DEVICES)}, got {self.device!r}.")
        if self.weights_dtype not in WEIGHT_DTYPES:
            raise TrainError(
                f"weights_dtype must be one of {', '.join(WEIGHT_DTYPES)}, got {self.weights_dtype!r}."
            )
        set_("out_dir", Path(self.out_dir))
        if self.data is not None:
            set_("data", Path(self.data))
        if self.init_weights is not None:
            set_("init_weights", Path(self.init_weights))
        for name in ("steps", "batch_size", "checkpoint_every", "crop_stages", "class_weight_images"):
            if int(getattr(self, name)) < 1:
                raise TrainError(f"{name} must be at least 1, got {getattr(self, name)}.")
        if self.threads is not None and self.threads < 1:
            raise TrainError(f"threads must be at least 1 (or None), got {self.threads}.")
        if self.workers < 0:
            raise TrainError(f"workers must be 0 or more, got {self.workers}.")
        if self.input_size is not None:
            width, height = _pair(self.input_size, "input_size", int)
            if width < 8 or height < 8 or width % 8 or height % 8:
                raise TrainError(f"input_size must be positive multiples of 8, got {width}x{height}.")
            set_("input_size", (width, height))
        if not 8 <= self.crop_min <= self.crop_max or self.crop_min % 8 or self.crop_max % 8:
            raise TrainError(
                f"crop sizes must be multiples of 8 with 8 <= crop_min <= crop_max, "
                f"got {self.crop_min} and {self.crop_max}."
            )
        for name in ("scale_range", "lane_scale_range", "dim_range"):
            low, high = _pair(getattr(self, name), name, float)
            if not 0 < low <= high:
                raise TrainError(f"{name} must be a positive range (low <= high), got {(low, high)}.")
            set_(name, (low, high))
        for name in ("lr", "delta_v", "delta_d", "class_weight_c", "lane_thickness_720"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise TrainError(f"{name} must be a positive number, got {getattr(self, name)}.")
        for name in (
            "weight_decay",
            "lr_power",
            "rotation_deg",
            "lane_rotation_deg",
            "brightness",
            "contrast",
            "saturation",
            "hue_deg",
            "var_weight",
            "dist_weight",
            "reg_weight",
            "binary_weight",
            "embedding_weight",
            "dice_smooth",
        ):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise TrainError(f"{name} must be a number >= 0, got {getattr(self, name)}.")
        if self.class_weight_c <= 1.0:
            raise TrainError(f"class_weight_c must be above 1 (ln(c) > 0), got {self.class_weight_c}.")
        if self.delta_d <= self.delta_v:
            raise TrainError(f"delta_d ({self.delta_d}) must exceed delta_v ({self.delta_v}).")

    @property
    def network_size(self) -> tuple[int, int]:
        """(width, height) of the network input written into the checkpoint."""
        return self.input_size or DEFAULT_INPUT_SIZE[self.task]

    @property
    def checkpoint_name(self) -> str:
        return f"{self.task}.pth"

    def to_dict(self) -> dict[str, object]:
        """Plain JSON/pickle-safe types (paths as text), for the training state and ``training.json``."""
        out = asdict(self)
        for key, value in out.items():
            if isinstance(value, Path):
                out[key] = str(value)
            elif isinstance(value, tuple):
                out[key] = list(value)
        return out

    def result_settings(self) -> dict[str, object]:
        """The settings that decide the trained weights (all but ``RESUMABLE_CHANGES`` and notes)."""
        return {k: v for k, v in self.to_dict().items() if k not in RESUMABLE_CHANGES}
