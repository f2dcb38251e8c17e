"""What a map rule sees of one pixel: the features of the algorithms' regions that cover it.

For each algorithm, in the rule's order: whether the pixel is inside one of its regions (0/1), that
region's solidity, its area as a share of the map, and its rank by area among that algorithm's regions
(1 = the largest; 0 outside any); then the number of algorithms whose regions cover the pixel, and the
pixel's row as a fraction of the height (its centre: (y + 0.5) / H). Where one algorithm's own
regions overlap (two adjacent lanes' shared edge) the pixel takes the largest one's.

Every feature but the row is constant over a region, so a frame is held as ``Cells``: per algorithm
a label layer (0 outside, k for its k-th largest region) and a table of its regions' features. The
map rules (``fusion.learned_rule``) and the fitting of one (``training.fusion_fit``) read pixels
through it, so that both see the same numbers.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

#: Each algorithm's features, in order.
PER_ALGORITHM = ("inside", "solidity", "area_share", "area_rank")
#: The pixel's own, after every algorithm's.
PER_PIXEL = ("covering", "row")


def feature_names(algorithms: Sequence[str]) -> list[str]:
    """The features' names in the order the columns come: ``ALGORITHM.FEATURE``…, covering, row."""
    return [f"{name}.{feature}" for name in algorithms for feature in PER_ALGORITHM] + list(PER_PIXEL)


@dataclass(frozen=True, slots=True)
class AlgorithmCells:
    """One algorithm's regions in a frame: ``labels`` (H×W int32, 0 outside, k inside its k-th largest
    region) and ``table`` ((K + 1) × 4: row k the k-th region's features, row 0 zeros)."""

    labels: np.ndarray
    table: np.ndarray


@dataclass(frozen=True, slots=True)
class Cells:
    """A frame's regions as a map rule reads them (see the module docstring), the algorithms in the
    rule's order."""

    algorithms: tuple[AlgorithmCells, ...]
    shape: tuple[int, int]

    def covering(self) -> np.ndarray:
        """H×W: how many algorithms' regions cover each pixel (float32)."""
        out = np.zeros(self.shape, np.float32)
        for cells in self.algorithms:
            out += cells.labels > 0
        return out

    def rows(self) -> np.ndarray:
        """(H,): each row's centre as a fraction of the height."""
        height = self.shape[0]
        return ((np.arange(height, dtype=np.float32) + 0.5) / height).astype(np.float32)

    def features_at(self, index: np.ndarray) -> np.ndarray:
        """The features (``feature_names``' columns, float64) of the pixels at flat ``index``."""
        columns = [cells.table[cells.labels.ravel()[index]] for cells in self.algorithms]
        covering = self.covering().ravel()[index]
        rows = self.rows()[index // self.shape[1]]
        return np.column_stack([*columns, covering, rows]).astype(np.float64)


def algorithm_cells(
    masks: Sequence[np.ndarray], solidities: Sequence[float], shape: tuple[int, int]
) -> AlgorithmCells:
    """One algorithm's cells from its regions' masks (bool, at the map's ``shape``) and solidities."""
    areas = [int(np.count_nonzero(m)) for m in masks]
    order = sorted(range(len(masks)), key=lambda i: (-areas[i], i))  # rank 1 = the largest
    labels = np.zeros(shape, np.int32)
    table = np.zeros((len(masks) + 1, len(PER_ALGORITHM)), np.float64)
    pixels = shape[0] * shape[1]
    for rank in range(len(order), 0, -1):  # the smallest first: a larger region, drawn later, wins
        i = order[rank - 1]
        labels[masks[i]] = rank
        table[rank] = (1.0, solidities[i], areas[i] / pixels, float(rank))
    return AlgorithmCells(labels, table)


def frame_cells(
    regions: Mapping[str, Sequence[tuple[np.ndarray, float]]],
    algorithms: Sequence[str],
    shape: tuple[int, int],
) -> Cells:
    """A frame's cells: ``regions`` maps each algorithm to its regions' (mask, solidity) at the map's
    ``shape``; ``algorithms`` is the rule's order (an algorithm absent found nothing)."""
    found = []
    for name in algorithms:
        pairs = regions.get(name, ())
        found.append(algorithm_cells([m for m, _ in pairs], [s for _, s in pairs], shape))
    return Cells(tuple(found), shape)


__all__ = [
    "PER_ALGORITHM",
    "PER_PIXEL",
    "AlgorithmCells",
    "Cells",
    "algorithm_cells",
    "feature_names",
    "frame_cells",
]
