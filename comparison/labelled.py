"""Each run's fused map scored against labels, as ``roadconf eval road`` scores it, over the frames both
runs hold: first each run's pooled histogram (its MaxF, AP, ECE and the threshold of its MaxF), then,
frame by frame, each run's F at its own pooled threshold.

A frame is "better" in B when its F rose by ``UNCHANGED`` (0.01) or more, "worse" when it fell by as
much, "unchanged" otherwise. Frames without a label are not scored (and counted).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from evaluation.road_labels import LabelSet
from evaluation.road_run import at_label_size
from evaluation.road_scores import Histogram, best_level, f_at, frame_histogram, scores

#: |ΔF| below this is "unchanged".
UNCHANGED = 0.01


@dataclass
class Pooled:
    """Both runs' histograms over the labelled frames both hold."""

    a: Histogram = field(default_factory=Histogram)
    b: Histogram = field(default_factory=Histogram)
    frames: int = 0
    without_labels: int = 0

    def __iadd__(self, other: Pooled) -> Pooled:
        self.a += other.a
        self.b += other.b
        self.frames += other.frames
        self.without_labels += other.without_labels
        return self

    def levels(self) -> tuple[int | None, int | None]:
        """The k (threshold k/255) of each run's MaxF."""
        return best_level(self.a), best_level(self.b)

    def summary(self) -> dict[str, Any]:
        """Both runs' MaxF, AP, ECE (and the rest of ``scores``) over these frames."""
        return {"frames": self.frames, "a": scores(self.a), "b": scores(self.b)}


class Labelled:
    """The labels a comparison scores by (``LabelSet``) and, once known, each run's threshold."""

    def __init__(self, labels: LabelSet) -> None:
        self.labels = labels
        self.levels: tuple[int | None, int | None] = (None, None)

    def histograms(
        self, row: dict[str, Any], a_u8: np.ndarray | None, b_u8: np.ndarray | None
    ) -> tuple[Histogram, Histogram] | None:
        """The frame's histogram in each run (None when it has no label); a missing map predicts no road."""
        label = self.labels.match(row)
        if label is None:
            return None
        truth = self.labels.read(label, (int(row["width"]), int(row["height"])))
        shape = (int(truth.shape[0]), int(truth.shape[1]))
        return (
            frame_histogram(at_label_size(a_u8, shape), truth),
            frame_histogram(at_label_size(b_u8, shape), truth),
        )

    def f_values(self, hists: tuple[Histogram, Histogram]) -> tuple[float, float]:
        """Each run's F of the frame at its own pooled threshold."""
        return f_at(hists[0], self.levels[0]), f_at(hists[1], self.levels[1])


def verdict(delta_f: float | None) -> str | None:
    """``better``, ``worse`` or ``unchanged`` for B against A (None: the frame has no F)."""
    if delta_f is None:
        return None
    if delta_f >= UNCHANGED:
        return "better"
    if delta_f <= -UNCHANGED:
        return "worse"
    return "unchanged"
