"""The CULane lane benchmark (precision, recall, F1) as the CULane authors define it.

Each lane, label or prediction, is a list of (x, y) points in the frame; both are drawn on CULane's
1640×590 canvas (points scaled from the frame's size), interpolated by a cubic spline through the
points (a lower degree for fewer points) and drawn as a line ``width`` = 30 pixels wide. The IoU of
every prediction with every label lane is taken on those drawings; predictions and labels are paired
one to one by the largest total IoU (the Hungarian method), and a pair is a true positive when its IoU
is at least ``iou_threshold`` (0.5). Every other prediction is a false positive, every other label
lane a false negative. Over a set, TP, FP and FN are summed; precision = TP / (TP + FP), recall =
TP / (TP + FN), F1 their harmonic mean (0 where undefined).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.interpolate import splev, splprep
from scipy.optimize import linear_sum_assignment

from evaluation.config import CulaneSettings

#: CULane's frame size (width, height): lanes are drawn and compared at it.
CULANE_SIZE = (1640, 590)
#: Points interpolated between two points of a lane before it is drawn.
_STEPS_BETWEEN = 50

Lane = Sequence[tuple[float, float]]


@dataclass(frozen=True, slots=True)
class CulaneCounts:
    """True positives, false positives and false negatives, with the ratios they give."""

    tp: int = 0
    fp: int = 0
    fn: int = 0

    def __add__(self, other: CulaneCounts) -> CulaneCounts:
        return CulaneCounts(self.tp + other.tp, self.fp + other.fp, self.fn + other.fn)

    @property
    def precision(self) -> float:
        return self.tp / (self.tp + self.fp) if self.tp + self.fp else 0.0

    @property
    def recall(self) -> float:
        return self.tp / (self.tp + self.fn) if self.tp + self.fn else 0.0

    @property
    def f1(self) -> float:
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r) if p + r else 0.0


def _interpolated(points: np.ndarray) -> np.ndarray:
    """The lane's points with a cubic spline through them (degree lowered for fewer points)."""
    _, first = np.unique(points, axis=0, return_index=True)
    points = points[np.sort(first)]
    if len(points) < 2:
        return points
    degree = min(3, len(points) - 1)
    tck, _ = splprep([points[:, 0], points[:, 1]], s=0, k=degree)
    u = np.linspace(0.0, 1.0, (len(points) - 1) * _STEPS_BETWEEN + 1)
    return np.stack(splev(u, tck), axis=1)


def draw_lane(lane: Lane, frame_size: tuple[int, int], settings: CulaneSettings) -> np.ndarray:
    """The lane (points in a ``frame_size`` (w, h) frame) drawn on the 1640×590 canvas, as a bool mask."""
    canvas = np.zeros(CULANE_SIZE[::-1], np.uint8)
    points = np.asarray(lane, np.float64).reshape(-1, 2)
    if len(points) == 0:
        return canvas.view(np.bool_)
    scale = np.array([CULANE_SIZE[0] / frame_size[0], CULANE_SIZE[1] / frame_size[1]])
    drawn = np.rint(_interpolated(points * scale)).astype(np.int32)
    if len(drawn) == 1:
        cv2.circle(canvas, (int(drawn[0, 0]), int(drawn[0, 1])), settings.width // 2, 1, -1)
    else:
        cv2.polylines(canvas, [drawn], False, 1, settings.width)
    return canvas.view(np.bool_)


def iou_matrix(
    predicted: Sequence[Lane], labels: Sequence[Lane], frame_size: tuple[int, int], settings: CulaneSettings
) -> np.ndarray:
    """(P, G) IoU of each prediction's drawing with each label lane's."""
    ours = [draw_lane(lane, frame_size, settings).ravel() for lane in predicted]
    theirs = [draw_lane(lane, frame_size, settings).ravel() for lane in labels]
    out = np.zeros((len(ours), len(theirs)))
    for i, a in enumerate(ours):
        for j, b in enumerate(theirs):
            union = np.count_nonzero(a | b)
            out[i, j] = np.count_nonzero(a & b) / union if union else 0.0
    return out


def score_frame(
    predicted: Sequence[Lane],
    labels: Sequence[Lane],
    frame_size: tuple[int, int] = CULANE_SIZE,
    settings: CulaneSettings | None = None,
) -> tuple[CulaneCounts, list[float]]:
    """One frame's TP / FP / FN and the IoU of each matched pair (see the module docstring)."""
    settings = settings or CulaneSettings()
    if not predicted or not labels:
        return CulaneCounts(0, len(predicted), len(labels)), []
    ious = iou_matrix(predicted, labels, frame_size, settings)
    rows, cols = linear_sum_assignment(-ious)
    matched = [float(ious[r, c]) for r, c in zip(rows, cols, strict=True)]
    tp = sum(1 for iou in matched if iou >= settings.iou_threshold)
    return CulaneCounts(tp, len(predicted) - tp, len(labels) - tp), sorted(matched, reverse=True)


@dataclass(frozen=True, slots=True)
class CulaneFrame:
    """One listed image: its counts, the IoU of each matched pair, and why it could not be scored."""

    image: str
    counts: CulaneCounts
    ious: tuple[float, ...] = ()
    n_predicted: int = 0
    n_labels: int = 0
    error: str | None = None
    scored: bool = True


@dataclass(frozen=True, slots=True)
class CulaneResult:
    """The benchmark over a list: the summed counts and every frame."""

    frames: tuple[CulaneFrame, ...]
    settings: CulaneSettings

    @property
    def counts(self) -> CulaneCounts:
        total = CulaneCounts()
        for frame in self.frames:
            total = total + frame.counts
        return total

    @property
    def n_errors(self) -> int:
        return sum(1 for f in self.frames if f.error)

    def to_dict(self) -> dict[str, object]:
        counts = self.counts
        return {
            "benchmark": "culane",
            "n_frames": len(self.frames),
            "n_scored": sum(1 for f in self.frames if f.scored),
            "precision": counts.precision,
            "recall": counts.recall,
            "f1": counts.f1,
            "tp": counts.tp,
            "fp": counts.fp,
            "fn": counts.fn,
            "width": self.settings.width,
            "iou_threshold": self.settings.iou_threshold,
            "n_errors": self.n_errors,
            "frames": [
                {
                    "image": f.image,
                    "tp": f.counts.tp,
                    "fp": f.counts.fp,
                    "fn": f.counts.fn,
                    "precision": f.counts.precision,
                    "recall": f.counts.recall,
                    "f1": f.counts.f1,
                    "n_predicted_lanes": f.n_predicted,
                    "n_label_lanes": f.n_labels,
                    "matched_ious": list(f.ious),
                    "scored": f.scored,
                    "error": f.error,
                }
                for f in self.frames
            ],
        }
