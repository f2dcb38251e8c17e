"""A road confidence map scored against road labels, as KITTI's road benchmark scores one.

Every map is 8-bit: a stored map holds round(255·C) (``reports.image_codec.confidence_to_u8``), so a
pixel's value v says C = v/255, and at a threshold t = k/255 (k = 1…255; t = 0 would call everything
road) it is predicted road when v ≥ k. A label holds 1 (road), 0 (not road) or ``IGNORED``; only the
first two are scored. A ``Histogram`` counts, for each value v, the road and the not-road pixels that
have it, so every figure follows from 2 × 256 counts, pooled over any number of frames, whatever their
number (memory does not grow with a job):

- precision, recall and F1 at each k; MaxF the largest F1, and at its k (the lowest k of a tie)
  precision, recall, FPR, FNR and the threshold k/255 (none when nothing is ever predicted road);
- AP: the KITTI devkit's 11-point interpolated average precision: at each recall level r = 0, 0.1, …, 1
  the highest precision of a threshold whose recall is at least r (0 where none), averaged;
- IoU of C ≥ 0.5 (v ≥ 128) with the road;
- ECE over 10 bins of C, [b/10, (b+1)/10) with the last closed: Σ (n_b/N)·|mean C − road share|.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

#: A label's value for a pixel that is not scored (KITTI's outside the valid area, Cityscapes' void).
IGNORED = 255
#: The thresholds' values: k of t = k/255.
LEVELS = np.arange(1, 256)
#: The value from which C ≥ 0.5 (127.5 / 255 rounds up to 128).
HALF = 128
#: The devkit's recall levels for the interpolated AP.
RECALL_LEVELS = np.linspace(0.0, 1.0, 11)
ECE_BINS = 10
_EXACT_COUNTS = (1 << 24) - 1


@dataclass
class Histogram:
    """Road and not-road pixels of each 8-bit value, summed over frames (``add``, ``+``)."""

    road: np.ndarray = field(default_factory=lambda: np.zeros(256, np.int64))
    other: np.ndarray = field(default_factory=lambda: np.zeros(256, np.int64))

    def add(self, values: np.ndarray, label: np.ndarray) -> None:
        """Count a frame: its map's 8-bit ``values`` against its ``label`` (1, 0 or ``IGNORED``)."""
        self += frame_histogram(values, label)

    def __iadd__(self, other: Histogram) -> Histogram:
        self.road += other.road
        self.other += other.other
        return self

    @property
    def pixels(self) -> int:
        return int(self.road.sum() + self.other.sum())

    @property
    def positives(self) -> int:
        return int(self.road.sum())


def frame_histogram(values: np.ndarray, label: np.ndarray) -> Histogram:
    """One frame's ``Histogram``: its map's 8-bit ``values`` against its ``label``, the same shape."""
    if values.shape != label.shape or values.dtype != np.uint8:
        raise ValueError(
            f"a {values.dtype} map of {values.shape} cannot be scored against a label of {label.shape}"
        )
    counts = np.zeros((256, 2), np.int64)
    rows = max(1, _EXACT_COUNTS // max(values.shape[1], 1))
    for top in range(0, values.shape[0], rows):  # calcHist counts in float32: exact below 2**24
        strip = values[top : top + rows], label[top : top + rows]
        counts += cv2.calcHist(strip, [0, 1], None, [256, 2], [0, 256, 0, 2]).astype(np.int64)
    return Histogram(counts[:, 1].copy(), counts[:, 0].copy())


def _at_levels(hist: Histogram) -> tuple[np.ndarray, np.ndarray]:
    """True and false positives at each threshold k = 1…255 (pixels of value ≥ k)."""
    tp = np.cumsum(hist.road[::-1])[::-1][1:]
    fp = np.cumsum(hist.other[::-1])[::-1][1:]
    return tp.astype(np.float64), fp.astype(np.float64)


def _ratio(a: np.ndarray | float, b: np.ndarray | float) -> Any:
    """a / b, 0 where b is 0."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return np.divide(a, b, out=np.zeros(np.broadcast(a, b).shape), where=b > 0)


def f_at(hist: Histogram, k: int | None) -> float:
    """F1 of the threshold k/255 (0 where ``k`` is None: nothing is ever predicted road)."""
    if k is None:
        return 0.0
    tp, fp = float(hist.road[k:].sum()), float(hist.other[k:].sum())
    fn = float(hist.road[:k].sum())
    return float(_ratio(2 * tp, 2 * tp + fp + fn))


def scores(hist: Histogram) -> dict[str, Any]:
    """Every figure of the module docstring for ``hist``'s pixels, as the JSON names them."""
    tp, fp = _at_levels(hist)
    positives, negatives = float(hist.road.sum()), float(hist.other.sum())
    fn, tn = positives - tp, negatives - fp
    precision, recall = _ratio(tp, tp + fp), _ratio(tp, positives)
    f1 = _ratio(2 * tp, 2 * tp + fp + fn)
    predicted = (tp + fp) > 0
    best = int(np.argmax(np.where(predicted, f1, -1.0))) if predicted.any() else None
    ap = 0.0
    for level in RECALL_LEVELS:
        reached = predicted & (recall >= level - 1e-12)
        ap += float(precision[reached].max()) if reached.any() else 0.0
    ap /= len(RECALL_LEVELS)
    half = HALF - 1  # the index of k = 128
    iou = float(_ratio(tp[half], tp[half] + fp[half] + fn[half]))

    def at(values: np.ndarray) -> float | None:
        return None if best is None else float(values[best])

    return {
        "max_f": at(f1) if best is not None else 0.0,
        "ap": ap,
        "precision": at(precision),
        "recall": at(recall),
        "fpr": at(_ratio(fp, fp + tn)),
        "fnr": at(_ratio(fn, tp + fn)),
        "threshold": None if best is None else float(LEVELS[best]) / 255.0,
        "iou_at_0_5": iou,
        "ece": expected_calibration_error(hist),
        "pixels": hist.pixels,
        "positives": hist.positives,
    }


def best_level(hist: Histogram) -> int | None:
    """The k of MaxF (None when nothing is ever predicted road)."""
    threshold = scores(hist)["threshold"]
    return None if threshold is None else round(threshold * 255)


def calibration_bins(hist: Histogram) -> list[dict[str, float]]:
    """Per bin of C (``ECE_BINS``): its pixels, their mean C and their share of road (the reliability
    diagram's points)."""
    values = np.arange(256) / 255.0
    bins = np.minimum((values * ECE_BINS).astype(int), ECE_BINS - 1)
    out = []
    for b in range(ECE_BINS):
        members = bins == b
        road, other = hist.road[members], hist.other[members]
        n = float(road.sum() + other.sum())
        mean = float(((road + other) * values[members]).sum() / n) if n else 0.0
        share = float(road.sum() / n) if n else 0.0
        out.append({"low": b / ECE_BINS, "pixels": n, "mean_confidence": mean, "road_share": share})
    return out


def expected_calibration_error(hist: Histogram) -> float:
    """ECE over ``ECE_BINS`` bins of C (see the module docstring); 0 for no pixel."""
    total = hist.pixels
    if not total:
        return 0.0
    bins = calibration_bins(hist)
    return float(sum(b["pixels"] / total * abs(b["mean_confidence"] - b["road_share"]) for b in bins))


def precision_recall_curve(hist: Histogram) -> list[tuple[float, float]]:
    """(recall, precision) at each threshold a pixel is predicted road, from the lowest t up."""
    tp, fp = _at_levels(hist)
    predicted = (tp + fp) > 0
    recall, precision = _ratio(tp, float(hist.road.sum())), _ratio(tp, tp + fp)
    return [(float(r), float(p)) for r, p, ok in zip(recall, precision, predicted, strict=True) if ok]
