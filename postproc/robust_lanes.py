"""The robust lane method: lines split and fitted, ordered where they meet the bottom, and lane polygons
that follow both curves.

The paper's method (``lines``, ``polygons``) orders lines by their pixels' centroid and joins each
pair by four corner points; on a curving road, or when one cluster holds two lines, those polygons
cross and the vehicle's own lane may get none. Here a cluster holding several lines is split
(``postproc.lane_split``), each line gets a robust fit x(y) (``lane_fit``), lines are ordered by their
x at the bottom row, and the lane between two adjacent lines covers, on every row both lines span and
where the left one is left of the right one, the pixels from the left curve (included) to the right
curve (excluded): adjacent lanes share a boundary and never a pixel, and no two lanes cross. A line
that leaves the image through its side (a lane line beside the ego lane, on a wide road) bounds its
lane along that side down to the image's bottom, where the road goes on: the lane does not stop in a
flat cut at the row the line left the picture.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from postproc.lane_fit import LineFit, fit_line
from postproc.lane_split import DEFAULT_SPLIT, split_lines
from postproc.lines import LaneLine, sort_lines
from postproc.polygons import LanePolygon
from postproc.region import outline_of

#: Points of each side of a lane's outline at most (the outline is for drawing).
_OUTLINE_POINTS = 24
#: How near (a share of the width, and of the height) a line's last row must come to a side of the
#: image, and stop above its bottom, for the line to leave the image through that side.
_SIDE_MARGIN = 0.02


def robust_lines(cleaned: np.ndarray, degree: int = 2) -> tuple[list[LaneLine], list[LineFit]]:
    """The lines of a cleaned instance map, each cluster split into its lines, with their fits,
    ordered left to right by their x at the map's bottom row. A cluster too short to be a line
    (``postproc.lane_split.SplitSettings.is_line``: a stray piece between two lines would cut
    their lane in two) is left out."""
    height = cleaned.shape[0]
    lines = [
        line
        for line in sort_lines(split_lines(cleaned))
        if DEFAULT_SPLIT.is_line(line.n_pixels, float(line.ys.max() - line.ys.min() + 1), height)
    ]
    fits = [fit_line(line.xs, line.ys, degree) for line in lines]
    bottom = cleaned.shape[0] - 1.0
    order = sorted(range(len(lines)), key=lambda i: (float(fits[i].x_at(bottom)), lines[i].instance_id))
    return [lines[i] for i in order], [fits[i] for i in order]


def _longest_run(valid: np.ndarray) -> slice | None:
    """The longest stretch of True in ``valid``, or None when it has fewer than two."""
    padded = np.concatenate([[False], valid, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    starts, stops = edges[::2], edges[1::2]
    if starts.size == 0:
        return None
    k = int(np.argmax(stops - starts))
    return slice(int(starts[k]), int(stops[k])) if stops[k] - starts[k] >= 2 else None


def _outline(rows: np.ndarray, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    picks = np.unique(np.linspace(0, rows.size - 1, min(rows.size, _OUTLINE_POINTS)).round().astype(int))
    down = np.stack([left[picks], rows[picks]], axis=1)
    up = np.stack([right[picks], rows[picks]], axis=1)[::-1]
    return np.concatenate([down, up]).astype(np.float32)


def curved_polygons(fits: Sequence[LineFit], shape: tuple[int, int]) -> list[LanePolygon]:
    """The lane between each pair of adjacent fitted lines (ordered left to right) over the rows they
    share; a pair that shares fewer than two rows where left < right gets none.

    Lines ordered at the bottom may still cross higher up (a far line's fit swinging across); the
    lanes nearest the image's bottom centre then keep the pixels two would claim, so that no pixel
    is in two lanes.
    """
    lanes = _lanes(fits, shape)
    bottom, centre = shape[0] - 1.0, (shape[1] - 1) / 2
    taken = np.zeros(shape, np.bool_)
    kept: dict[int, LanePolygon] = {}
    for polygon in sorted(lanes, key=lambda p: abs(_middle(fits, p.left, bottom) - centre)):
        overlap = polygon.mask & taken
        if overlap.any():
            mask = polygon.mask & ~taken
            if not mask.any():
                continue
            polygon = LanePolygon(left=polygon.left, vertices=outline_of(mask), mask=mask)
        taken |= polygon.mask
        kept[polygon.left] = polygon
    return [kept[left] for left in sorted(kept)]


def _middle(fits: Sequence[LineFit], left: int, row: float) -> float:
    return float(fits[left].x_at(row) + fits[left + 1].x_at(row)) / 2


def side_exit(fit: LineFit, shape: tuple[int, int]) -> float | None:
    """Where a line that leaves the image through its left or right side goes on: x = 0 or the image's
    width below its last row; None for a line that reaches the bottom or ends inside the image."""
    height, width = shape
    if fit.bottom >= height - 1 - _SIDE_MARGIN * height:
        return None
    x = float(fit.x_at(fit.bottom))
    if x <= _SIDE_MARGIN * width:
        return 0.0
    if x >= (1 - _SIDE_MARGIN) * width - 1:
        return float(width)
    return None


def _line_x(fit: LineFit, side: float | None, rows: np.ndarray) -> np.ndarray:
    """x of a lane's boundary at ``rows``: the line's curve, and below a line that leaves the image
    through its ``side`` (``side_exit``), that side (the lane goes on along it to the image's bottom)."""
    xs = fit.x_at(rows)
    return xs if side is None else np.where(rows > fit.bottom, side, xs)


def _lanes(fits: Sequence[LineFit], shape: tuple[int, int]) -> list[LanePolygon]:
    height, width = shape
    columns = np.arange(width, dtype=np.float64)[None, :]
    sides = [side_exit(fit, shape) for fit in fits]
    # the lowest row of each line's boundary: the image's bottom below a line that leaves through a side
    lowest = [
        height - 1 if side is not None else int(np.floor(f.bottom))
        for f, side in zip(fits, sides, strict=True)
    ]
    polygons = []
    for index, (left, right) in enumerate(itertools.pairwise(fits)):
        top = max(int(np.ceil(left.top)), int(np.ceil(right.top)), 0)
        bottom = min(lowest[index], lowest[index + 1], height - 1)
        if bottom - top < 1:
            continue
        rows = np.arange(top, bottom + 1)
        xl, xr = _line_x(left, sides[index], rows), _line_x(right, sides[index + 1], rows)
        span = _longest_run(xr - xl >= 1.0)
        if span is None:
            continue
        rows, xl, xr = rows[span], xl[span], xr[span]
        mask = np.zeros(shape, np.bool_)
        mask[rows] = (columns >= xl[:, None]) & (columns < xr[:, None])
        if not mask.any():
            continue
        outline = _outline(rows.astype(np.float64), np.clip(xl, 0, width - 1), np.clip(xr, 0, width - 1))
        polygons.append(LanePolygon(left=index, vertices=outline, mask=mask))
    return polygons


def fit_strip(fit: LineFit, step: float = 4.0) -> np.ndarray:
    """The fitted curve over its rows as a (K, 2) float32 strip of (x, y), for drawing."""
    rows = np.arange(fit.top, fit.bottom + step / 2, step)
    rows = np.append(rows[rows < fit.bottom], fit.bottom)
    return np.stack([fit.x_at(rows), rows], axis=1).astype(np.float32)
