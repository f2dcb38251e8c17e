"""Step 4 of post-processing: LaneNet's instances as lane lines, sorted left to right.

Tie-breaks (documented because many pixels share a row): a line's top-most point is at the smallest
row holding any of its pixels, with x the mean x of its pixels in that row; the bottom-most point
likewise at the largest row. The centroid is the mean (x, y) of all its pixels. Lines are sorted by
centroid x; equal centroids keep the order of their instance ids.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.pixels import nonzero_pixels
from postproc.masks import check_instance_map


@dataclass(frozen=True, slots=True, eq=False)
class LaneLine:
    """One lane line: its instance id in the map, its pixels and the points the polygons are built from.

    Points are (x, y) in pixels of the instance map; ``xs``/``ys`` are the line's pixel coordinates.
    """

    instance_id: int
    xs: np.ndarray
    ys: np.ndarray
    centroid: tuple[float, float]
    top: tuple[float, float]
    bottom: tuple[float, float]

    @property
    def n_pixels(self) -> int:
        return int(self.xs.size)

    def row_strip(self) -> np.ndarray:
        """The line as a polyline for drawing: (M, 2) float32 of (mean x of the row, row), top to bottom."""
        rows, inverse = np.unique(self.ys, return_inverse=True)
        sums = np.bincount(inverse, weights=self.xs)
        counts = np.bincount(inverse)
        return np.stack([sums / counts, rows], axis=1).astype(np.float32)


def _row_mean_x(xs: np.ndarray, ys: np.ndarray, row: int) -> float:
    return float(xs[ys == row].mean())


def _line(instance_id: int, xs: np.ndarray, ys: np.ndarray) -> LaneLine:
    top_row, bottom_row = int(ys.min()), int(ys.max())
    return LaneLine(
        instance_id=instance_id,
        xs=xs,
        ys=ys,
        centroid=(float(xs.mean()), float(ys.mean())),
        top=(_row_mean_x(xs, ys, top_row), float(top_row)),
        bottom=(_row_mean_x(xs, ys, bottom_row), float(bottom_row)),
    )


def sort_lines(instances: np.ndarray) -> list[LaneLine]:
    """Every instance id present in ``instances`` (uint8, 0 = none) as a ``LaneLine``, left to right."""
    instances = check_instance_map(instances)
    ys, xs = nonzero_pixels(instances)
    if ys.size == 0:
        return []
    ids = instances[ys, xs]
    order = np.argsort(ids, kind="stable")
    ids, xs, ys = ids[order], xs[order], ys[order]
    unique_ids, starts = np.unique(ids, return_index=True)
    bounds = [*starts[1:], ids.size]
    lines = [
        _line(int(instance_id), xs[start:stop], ys[start:stop])
        for instance_id, start, stop in zip(unique_ids, starts, bounds, strict=True)
    ]
    return sorted(lines, key=lambda line: (line.centroid[0], line.instance_id))
