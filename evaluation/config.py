"""Settings of the evaluation (Cityscapes mIoU, TuSimple lane benchmark), in one frozen dataclass."""

from __future__ import annotations

from dataclasses import dataclass

from evaluation.errors import EvaluationError
from postproc.config import DEFAULT_POSTPROC, PostprocConfig


@dataclass(frozen=True, slots=True)
class EvaluationConfig:
    """How the two benchmarks are scored and how lane instances become TuSimple lanes.

    Cityscapes:
    - ``cityscapes_split``: the sub-folder of ``leftImg8bit/`` and ``gtFine/`` evaluated ("val").

    TuSimple scoring (defaults are the official ``evaluate/lane.py``):
    - ``pixel_thresh``: a predicted x is a hit when closer than this to the label's x, before the
      per-lane angle scaling (20 px at 1280x720; scale it for a resized set, e.g. 8 at 0.4x).
    - ``pt_thresh``: a label lane is matched when this fraction of its ``h_samples`` hit (0.85).
    - ``max_run_time_ms``: a frame predicted slower than this scores accuracy 0, FP 0, FN 1, as the
      official benchmark does (200 ms); ``None`` scores every frame whatever its time.

    Instance map -> lanes (``evaluation.job_lanes``):
    - ``postproc``: the batch job's post-processing settings, its lane method among them: the lanes
      scored are the job's own.
    - ``keep_lines``: score at most this many of the job's lines, those of most pixels (4, as LaneNet's
      own evaluation keeps; ``None`` = all).
    """

    cityscapes_split: str = "val"
    pixel_thresh: float = 20.0
    pt_thresh: float = 0.85
    max_run_time_ms: float | None = 200.0
    postproc: PostprocConfig = DEFAULT_POSTPROC
    keep_lines: int | None = 4

    def __post_init__(self) -> None:
        if not self.cityscapes_split or "/" in self.cityscapes_split:
            raise EvaluationError(f"cityscapes_split must be a folder name, got {self.cityscapes_split!r}.")
        if not self.pixel_thresh > 0:
            raise EvaluationError(f"pixel_thresh must be positive, got {self.pixel_thresh}.")
        if not 0.0 < self.pt_thresh <= 1.0:
            raise EvaluationError(f"pt_thresh must be in (0, 1], got {self.pt_thresh}.")
        if self.max_run_time_ms is not None and not self.max_run_time_ms > 0:
            raise EvaluationError(f"max_run_time_ms must be positive (or None), got {self.max_run_time_ms}.")
        if self.keep_lines is not None and self.keep_lines < 1:
            raise EvaluationError(f"keep_lines must be at least 1 (or None), got {self.keep_lines}.")


#: The widest lane CULane's comparison draws: its frames' width (1640), wider than any lane can be.
MAX_LANE_WIDTH = 1640


@dataclass(frozen=True, slots=True)
class CulaneSettings:
    """How CULane's benchmark compares lanes (``evaluation.culane``): the width in pixels each
    lane is drawn with at 1640×590 (30) and the IoU a prediction needs to be a true positive (0.5), as
    the CULane authors define them."""

    width: int = 30
    iou_threshold: float = 0.5

    def __post_init__(self) -> None:
        if self.width < 1:
            raise EvaluationError(f"the CULane lane width must be at least 1 pixel, got {self.width}.")
        if self.width > MAX_LANE_WIDTH:
            raise EvaluationError(
                f"the CULane lane width must be at most {MAX_LANE_WIDTH} pixels (the width "
                f"of its frames), got {self.width}."
            )
        if not 0.0 < self.iou_threshold <= 1.0:
            raise EvaluationError(f"the CULane IoU threshold must be in (0, 1], got {self.iou_threshold:g}.")
