"""Cityscapes per-class IoU and mIoU over the 19 train ids, as ``cityscapesscripts`` defines them.

The official ``evalPixelLevelSemanticLabeling.py`` accumulates one confusion matrix over the whole
dataset (not a mean of per-image IoUs) and, for each evaluated class c:
- TP = pixels of GT c predicted c;
- FN = pixels of GT c predicted anything else, *including* a class that is not evaluated;
- FP = pixels predicted c whose GT is another evaluated class (pixels with an ignored GT never count);
- IoU = TP / (TP + FP + FN), and nan when that is 0/0 (class absent from both GT and prediction);
- mIoU = mean of the IoUs that are not nan.
Here rows are GT train ids 0-18 (GT 255 is dropped) and there is one extra column, "other", for any
predicted value that is not a train id 0-18, so that such predictions are FN exactly as there.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from evaluation.cityscapes_labels import CLASS_NAMES, IGNORE, N_CLASSES
from evaluation.errors import EvaluationError


def confusion_matrix(pred: np.ndarray, gt: np.ndarray, n_classes: int = N_CLASSES) -> np.ndarray:
    """(n_classes, n_classes + 1) int64 counts: row = GT train id, column = predicted id or "other" last.

    ``gt`` holds train ids 0..n_classes-1 or ``IGNORE`` (those pixels are skipped); ``pred`` any
    integers of the same shape. Raises ``EvaluationError`` on a shape mismatch or a bad GT value.
    """
    pred, gt = np.asarray(pred), np.asarray(gt)
    if pred.shape != gt.shape:
        raise EvaluationError(
            f"prediction of shape {pred.shape} and ground truth of shape {gt.shape} differ."
        )
    if not (np.issubdtype(pred.dtype, np.integer) and np.issubdtype(gt.dtype, np.integer)):
        raise EvaluationError("prediction and ground truth must be integer train-id maps.")
    if pred.dtype == np.uint8 and gt.dtype == np.uint8 and n_classes < IGNORE:
        return _confusion_uint8(pred, gt, n_classes)
    gt = gt.astype(np.int64, copy=False).ravel()
    bad = ((gt < 0) | (gt >= n_classes)) & (gt != IGNORE)
    if bad.any():
        _bad_gt(int(gt[bad][0]), n_classes)
    keep = gt != IGNORE
    p = pred.astype(np.int64, copy=False).ravel()[keep]
    p = np.where((p >= 0) & (p < n_classes), p, n_classes)
    counts = np.bincount(gt[keep] * (n_classes + 1) + p, minlength=n_classes * (n_classes + 1))
    return counts.reshape(n_classes, n_classes + 1)


def _bad_gt(value: int, n_classes: int) -> None:
    raise EvaluationError(
        f"ground truth holds {value}, which is neither a train id 0-{n_classes - 1} nor {IGNORE}."
    )


def _confusion_uint8(pred: np.ndarray, gt: np.ndarray, n_classes: int) -> np.ndarray:
    """The same for uint8 maps (PNGs, the network's argmax): one 256 x 256 histogram of
    ``gt << 8 | pred`` as uint16, then folded; ~6x faster than the general path on 2048x1024."""
    pair = gt.astype(np.uint16).ravel() << 8
    pair |= pred.ravel()
    table = np.bincount(pair, minlength=1 << 16).reshape(256, 256)
    bad_rows = np.flatnonzero(table[n_classes:IGNORE].any(axis=1))
    if bad_rows.size:
        _bad_gt(int(bad_rows[0]) + n_classes, n_classes)
    out = np.empty((n_classes, n_classes + 1), dtype=np.int64)
    out[:, :n_classes] = table[:n_classes, :n_classes]
    out[:, n_classes] = table[:n_classes, n_classes:].sum(axis=1)
    return out


def iou_per_class(confusion: np.ndarray) -> np.ndarray:
    """IoU of each class from an accumulated confusion matrix (float64, nan where TP + FP + FN = 0)."""
    conf = np.asarray(confusion, dtype=np.int64)
    n = conf.shape[0]
    if conf.ndim != 2 or conf.shape[1] != n + 1:
        raise EvaluationError(f"a confusion matrix must be (n, n + 1), got {conf.shape}.")
    tp = np.diagonal(conf).copy()
    fn = conf.sum(axis=1) - tp
    fp = conf[:, :n].sum(axis=0) - tp
    denom = tp + fp + fn
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(denom > 0, tp / np.maximum(denom, 1), np.nan)


def mean_iou(ious: np.ndarray) -> float:
    """Mean of the IoUs that are not nan (nan if all are), as the official ``getScoreAverage``."""
    valid = np.asarray(ious, dtype=np.float64)
    valid = valid[~np.isnan(valid)]
    return float(valid.mean()) if valid.size else math.nan


def _nan_to_none(value: float) -> float | None:
    return None if math.isnan(value) else value


@dataclass(frozen=True, eq=False)
class CityscapesResult:
    """A Cityscapes evaluation: the accumulated confusion matrix, IoU per class, mIoU, what failed."""

    confusion: np.ndarray
    n_images: int
    errors: tuple[tuple[str, str], ...] = ()
    iou: np.ndarray = field(init=False)
    miou: float = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "iou", iou_per_class(self.confusion))
        object.__setattr__(self, "miou", mean_iou(self.iou))

    @property
    def class_iou(self) -> dict[str, float]:
        """IoU by class name (nan for a class absent from both GT and prediction)."""
        return {name: float(v) for name, v in zip(CLASS_NAMES, self.iou, strict=True)}

    def to_dict(self) -> dict[str, object]:
        """Plain JSON types; nan becomes null."""
        return {
            "benchmark": "cityscapes",
            "n_images": self.n_images,
            "miou": _nan_to_none(self.miou),
            "class_iou": {k: _nan_to_none(v) for k, v in self.class_iou.items()},
            "confusion_columns": [*CLASS_NAMES, "other"],
            "confusion": self.confusion.tolist(),
            "errors": [{"image": name, "error": error} for name, error in self.errors],
        }


def evaluate_pairs(
    pairs: Iterable[tuple[np.ndarray, np.ndarray]], errors: Iterable[tuple[str, str]] = ()
) -> CityscapesResult:
    """Accumulate (predicted train ids, GT train ids) pairs into one result."""
    conf = np.zeros((N_CLASSES, N_CLASSES + 1), dtype=np.int64)
    n = 0
    for pred, gt in pairs:
        conf += confusion_matrix(pred, gt)
        n += 1
    return CityscapesResult(conf, n, tuple(errors))
