"""The TuSimple lane benchmark (accuracy, FP, FN) exactly as TuSimple's ``evaluate/lane.py`` scores it.

Per frame, with P predicted and G label lanes, each a list of x at the label's ``h_samples`` rows
(negative = no lane there):
- a frame predicted slower than the run-time limit (200 ms), or with more than G + 2 predicted
  lanes, scores accuracy 0, FP 0, FN 1;
- each label lane gets a threshold ``pixel_thresh / cos(angle)``, the angle being that of a least-
  squares line x(y) through its points with x >= 0 (0 when it has fewer than two);
- the accuracy of a prediction against a label lane is the fraction of *all* ``h_samples`` where
  they agree within the threshold, a negative x on either side counting as -100: so rows where
  neither has a point agree, and rows where only one has a point disagree;
- each label lane takes its best prediction (one prediction may serve several label lanes); it is
  matched if that accuracy reaches ``pt_thresh`` (0.85), else it is a false negative;
- FP = P - matched lanes; with G > 4, the worst label lane's accuracy is dropped and one FN is
  forgiven; accuracy = sum / clamp(G, 1, 4), FP = FP / P (0 if P = 0), FN = FN / clamp(G, 1, 4).
Over a set: each sum divided by the number of labelled frames.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from evaluation.config import EvaluationConfig
from evaluation.errors import EvaluationError

#: What the official script puts in place of a negative x before comparing.
MISSING_X = -100.0
#: Label lanes beyond this many: the worst is dropped (accuracy) and one FN forgiven.
MAX_SCORED_LANES = 4
#: More predicted lanes than label lanes + this scores the frame as failed.
MAX_EXTRA_PREDICTIONS = 2


class FrameScore(NamedTuple):
    """One frame's accuracy, FP rate and FN rate (the failed-frame score is (0, 0, 1))."""

    accuracy: float
    fp: float
    fn: float


FAILED = FrameScore(0.0, 0.0, 1.0)


def lane_angle(xs: np.ndarray, y_samples: np.ndarray) -> float:
    """Angle (radians) of the least-squares line x = k y + b through the points with x >= 0; 0 if < 2."""
    xs, ys = np.asarray(xs, dtype=np.float64), np.asarray(y_samples, dtype=np.float64)
    valid = xs >= 0
    if np.count_nonzero(valid) < 2:
        return 0.0
    x, y = xs[valid], ys[valid]
    dy = y - y.mean()
    var = float(np.dot(dy, dy))
    slope = float(np.dot(dy, x - x.mean())) / var if var > 0 else 0.0
    return math.atan(slope)


def lane_threshold(xs: np.ndarray, y_samples: np.ndarray, pixel_thresh: float = 20.0) -> float:
    """The x tolerance of one label lane: ``pixel_thresh / cos(angle)``."""
    return pixel_thresh / math.cos(lane_angle(xs, y_samples))


def line_accuracy(pred: np.ndarray, gt: np.ndarray, thresh: float) -> float:
    """Fraction of the rows where prediction and label agree within ``thresh`` (negative x = -100)."""
    p = np.asarray(pred, dtype=np.float64)
    g = np.asarray(gt, dtype=np.float64)
    p = np.where(p >= 0, p, MISSING_X)
    g = np.where(g >= 0, g, MISSING_X)
    return float(np.count_nonzero(np.abs(p - g) < thresh)) / g.size


def bench(
    pred: Sequence[Sequence[float]],
    gt: Sequence[Sequence[float]],
    y_samples: Sequence[float],
    run_time_ms: float = 0.0,
    config: EvaluationConfig | None = None,
) -> FrameScore:
    """Score one frame's predicted lanes against its label lanes (see the module docstring).

    Raises ``EvaluationError`` if a lane does not have one x per ``h_samples`` row (the official
    script rejects the whole submission then).
    """
    config = config or EvaluationConfig()
    rows = len(y_samples)
    if rows == 0:
        raise EvaluationError("a label has no h_samples rows.")
    for kind, lanes in (("predicted", pred), ("label", gt)):
        for lane in lanes:
            if len(lane) != rows:
                raise EvaluationError(
                    f"a {kind} lane has {len(lane)} points but the label has {rows} h_samples rows."
                )
    too_slow = config.max_run_time_ms is not None and run_time_ms > config.max_run_time_ms
    if too_slow or len(gt) + MAX_EXTRA_PREDICTIONS < len(pred):
        return FAILED
    ys = np.asarray(y_samples, dtype=np.float64)
    line_accs: list[float] = []
    matched = 0
    fn = 0
    for lane in gt:
        thresh = lane_threshold(np.asarray(lane), ys, config.pixel_thresh)
        best = max((line_accuracy(np.asarray(p), np.asarray(lane), thresh) for p in pred), default=0.0)
        if best < config.pt_thresh:
            fn += 1
        else:
            matched += 1
        line_accs.append(best)
    fp = len(pred) - matched
    total = sum(line_accs)
    if len(gt) > MAX_SCORED_LANES:
        total -= min(line_accs)
        if fn > 0:
            fn -= 1
    scored = max(min(MAX_SCORED_LANES, len(gt)), 1)
    return FrameScore(total / scored, fp / len(pred) if pred else 0.0, fn / scored)


@dataclass(frozen=True, slots=True)
class TusimpleLabel:
    """One labelled frame: its ``raw_file`` key, label lanes and ``h_samples`` rows; ``extra`` keeps
    any other fields of the label line (e.g. another image path)."""

    raw_file: str
    lanes: tuple[tuple[float, ...], ...]
    h_samples: tuple[float, ...]
    extra: dict[str, object]


@dataclass(frozen=True, slots=True)
class TusimplePrediction:
    """One frame's predicted lanes (x per ``h_samples`` row, -2 = none) and its run time in ms.

    ``error`` is set when the frame could not be predicted (unreadable image...); it then scores
    as a failed frame (accuracy 0, FP 0, FN 1).
    """

    raw_file: str
    lanes: tuple[tuple[float, ...], ...]
    run_time_ms: float
    error: str = ""


@dataclass(frozen=True, slots=True)
class TusimpleFrameResult:
    """A prediction with its score."""

    prediction: TusimplePrediction
    n_label_lanes: int
    score: FrameScore
    over_time: bool


@dataclass(frozen=True, slots=True)
class TusimpleResult:
    """The benchmark over a set of labelled frames: the three means and every frame's score."""

    accuracy: float
    fp: float
    fn: float
    frames: tuple[TusimpleFrameResult, ...]
    config: EvaluationConfig

    @property
    def n_frames(self) -> int:
        return len(self.frames)

    @property
    def n_errors(self) -> int:
        return sum(1 for f in self.frames if f.prediction.error)

    @property
    def n_over_time(self) -> int:
        return sum(1 for f in self.frames if f.over_time)

    def to_dict(self) -> dict[str, object]:
        """Plain JSON types: the summary, the settings that define it, and one entry per frame."""
        times = [f.prediction.run_time_ms for f in self.frames if not f.prediction.error]
        return {
            "benchmark": "tusimple",
            "n_frames": self.n_frames,
            "accuracy": self.accuracy,
            "fp": self.fp,
            "fn": self.fn,
            "pixel_thresh": self.config.pixel_thresh,
            "pt_thresh": self.config.pt_thresh,
            "max_run_time_ms": self.config.max_run_time_ms,
            "n_over_time": self.n_over_time,
            "n_errors": self.n_errors,
            "mean_run_time_ms": float(np.mean(times)) if times else None,
            "frames": [
                {
                    "raw_file": f.prediction.raw_file,
                    "accuracy": f.score.accuracy,
                    "fp": f.score.fp,
                    "fn": f.score.fn,
                    "n_label_lanes": f.n_label_lanes,
                    "n_predicted_lanes": len(f.prediction.lanes),
                    "run_time_ms": f.prediction.run_time_ms,
                    "over_time": f.over_time,
                    "error": f.prediction.error,
                }
                for f in self.frames
            ],
        }


def score_predictions(
    predictions: Sequence[TusimplePrediction],
    labels: Sequence[TusimpleLabel],
    config: EvaluationConfig | None = None,
) -> TusimpleResult:
    """Score one prediction per labelled frame, matched by ``raw_file``, as ``bench_one_submit``.

    Raises ``EvaluationError`` if a label has no prediction, a prediction has no label, or a
    ``raw_file`` is predicted twice (the official script refuses such a submission).
    """
    config = config or EvaluationConfig()
    by_file = {label.raw_file: label for label in labels}
    if len(by_file) != len(labels):
        raise EvaluationError("the labels name the same raw_file more than once.")
    seen: set[str] = set()
    frames: list[TusimpleFrameResult] = []
    for pred in predictions:
        label = by_file.get(pred.raw_file)
        if label is None:
            raise EvaluationError(f"the prediction for {pred.raw_file} has no label.")
        if pred.raw_file in seen:
            raise EvaluationError(f"{pred.raw_file} is predicted more than once.")
        seen.add(pred.raw_file)
        over = config.max_run_time_ms is not None and pred.run_time_ms > config.max_run_time_ms
        if pred.error:
            score = FAILED
        else:
            try:
                score = bench(pred.lanes, label.lanes, label.h_samples, pred.run_time_ms, config)
            except EvaluationError as exc:
                raise EvaluationError(f"{pred.raw_file}: {exc}") from None
        frames.append(TusimpleFrameResult(pred, len(label.lanes), score, over))
    missing = [raw for raw in by_file if raw not in seen]
    if missing:
        raise EvaluationError(
            f"{len(missing)} labelled frame(s) have no prediction (the first: {missing[0]})."
        )
    num = max(len(labels), 1)
    return TusimpleResult(
        accuracy=sum(f.score.accuracy for f in frames) / num,
        fp=sum(f.score.fp for f in frames) / num,
        fn=sum(f.score.fn for f in frames) / num,
        frames=tuple(frames),
        config=config,
    )
