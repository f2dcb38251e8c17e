"""Model fitting of the classical ego-lane detector: the vanishing point of the marking segments, the
ego lane's two boundaries, and the checks that they can be a lane seen from a car.

Painted lane lines are parallel on the ground, so in the image they all run to one vanishing point:
where the segments slanting down-left (left of it) and those slanting down-right (right of it)
cross most, weighted by their paint. A segment counts towards a boundary only if it points at that
vanishing point (within ``VP_ANGLE``); it is placed by where the ray from the vanishing point
through its middle meets the road's bottom row, and segments placed close together form one
boundary. Two lane lines on one side of the car are at least a lane apart: of boundaries closer than
the narrowest lane, the one with the most paint stands (a line, not the seam or tyre streak beside
it). The ego lane is bounded by the nearest boundary left of the bottom centre (the camera's column)
and the nearest right of it, each fitted as a curve x(y). They must meet near the vanishing point,
in rows where a forward camera sees the horizon, and the lane's width at the bottom over its height
below that point, which on flat ground is the lane's width over the camera's height, must be a
lane's. Otherwise the next nearest boundaries are tried, and failing those there is no lane: no
guess is made. Pure functions over numpy arrays.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from postproc.lane_fit import LineFit, fit_line

#: |dx/dy| a lane boundary's segment may have: steeper is a pole or a car's side, flatter a stop
#: line, a shadow's edge or a car's bumper.
SLANT = (0.2, 5.0)
#: Rows (shares of the height) the vanishing point may lie in: a forward camera near level.
VANISH_ROWS = (0.15, 0.6)
#: How far from the centre column the vanishing point may lie, as a share of the width (a curve
#: ahead or a camera turned a little moves it).
VANISH_COLUMNS = 0.3
#: How far (degrees) a segment's direction may be from the direction to the vanishing point.
VP_ANGLE = 4.0
#: Segments whose rays meet the bottom row closer than this (share of the width) are one boundary.
BOUNDARY_GAP = 0.04
#: Rows a boundary's segments must cover, as a share of the road's rows (from the vanishing point
#: to the bottom): a dash and a half.
MIN_SPAN = 0.12
#: A boundary covering this share of the road's rows is fitted as a quadratic (a curve), else a line.
QUADRATIC_SPAN = 0.35
#: Lane width over the camera's height above the road (the lane's width at a row over that row's
#: distance below the vanishing point, on flat ground): 2.7-3.8 m lanes, cameras 1.2-2 m up.
LANE_RATIO = (1.4, 3.2)
#: How far the fitted boundaries' meeting point may be from the segments' vanishing point, as a
#: share of the width.
MEET_TOLERANCE = 0.08
#: Boundaries tried per side, nearest the centre first.
CANDIDATES = 2
#: Points per side of the lane's outline and per line strip (they are for drawing).
OUTLINE_POINTS = 24


@dataclass(frozen=True, slots=True)
class EgoLane:
    """The ego lane found in an image of ``shape`` (H, W): its left and right boundaries as curves
    x(y) and the rows ``top``..``bottom`` (inclusive) it covers, from where the boundaries meet to the
    road's bottom row; ``vanishing_point`` (x, y) of the marking segments."""

    left: LineFit
    right: LineFit
    top: int
    bottom: int
    shape: tuple[int, int]
    vanishing_point: tuple[float, float]

    def rows(self) -> np.ndarray:
        """The rows it covers, top to bottom."""
        return np.arange(self.top, self.bottom + 1, dtype=np.float64)

    def mask(self) -> np.ndarray:
        """Boolean H×W mask: on each covered row, the pixels from the left curve (included) to the
        right one (excluded)."""
        rows = self.rows()
        columns = np.arange(self.shape[1], dtype=np.float64)
        inside = (columns >= self.left.x_at(rows)[:, None]) & (columns < self.right.x_at(rows)[:, None])
        mask = np.zeros(self.shape, np.bool_)
        mask[self.top : self.bottom + 1] = inside
        return mask

    def strips(self) -> list[np.ndarray]:
        """The left and right boundaries over the covered rows as (K, 2) float32 (x, y) strips."""
        rows = self.rows()
        picks = np.unique(np.linspace(0, rows.size - 1, min(rows.size, OUTLINE_POINTS)).round().astype(int))
        ys = rows[picks]
        return [np.stack([fit.x_at(ys), ys], axis=1).astype(np.float32) for fit in (self.left, self.right)]

    def outline(self) -> np.ndarray:
        """(K, 2) float32 polygon: the left boundary down, the right one up."""
        left, right = self.strips()
        return np.concatenate([left, right[::-1]]).astype(np.float32)


def _slopes(segs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """dx/dy of each segment (y1 <= y2) and whether it slants like a lane boundary."""
    dy = segs[:, 3] - segs[:, 1]
    slope = (segs[:, 2] - segs[:, 0]) / np.where(dy > 0, dy, 1.0)
    steep = (dy > 0) & (np.abs(slope) >= SLANT[0]) & (np.abs(slope) <= SLANT[1])
    return slope, steep


def _lengths(segs: np.ndarray) -> np.ndarray:
    return np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])


def vanishing_point(
    segs: np.ndarray, paint: np.ndarray, shape: tuple[int, int]
) -> tuple[float, float] | None:
    """(x, y) where the segments slanting down-left and those slanting down-right cross most, in an
    image of ``shape`` (H, W); None when one side has no segment.

    Each segment's line votes at every row of ``VANISH_ROWS`` for the column bin (1/64 of the width,
    within ``VANISH_COLUMNS`` of the centre) it passes through, with its length times its mean
    ``paint`` contrast; the point is the bin where the geometric mean of the two sides' votes is
    highest, refined by least squares over the segments that point at it."""
    height, width = shape
    slope, steep = _slopes(segs)
    if not (steep & (slope < 0)).any() or not (steep & (slope > 0)).any():
        return None
    rows = np.arange(int(VANISH_ROWS[0] * height), int(VANISH_ROWS[1] * height) + 1, dtype=np.float64)
    bin_width = width / 64
    first = int((0.5 - VANISH_COLUMNS) * 64)
    n_bins = 64 - 2 * first
    strength = _lengths(segs) * paint
    votes = []
    for side in (steep & (slope < 0), steep & (slope > 0)):
        x_at = segs[side, 0] + slope[side] * (rows[:, None] - segs[side, 1])  # rows × segments
        bins = np.floor(x_at / bin_width).astype(np.int64) - first
        valid = (bins >= 0) & (bins < n_bins)
        index = (np.arange(rows.size)[:, None] * n_bins + bins)[valid]
        weight = np.broadcast_to(strength[side], x_at.shape)[valid]
        grid = np.bincount(index, weights=weight, minlength=rows.size * n_bins).reshape(rows.size, n_bins)
        smooth = 0.5 * grid  # a [1/4, 1/2, 1/4] kernel along the columns
        smooth[:, 1:] += 0.25 * grid[:, :-1]
        smooth[:, :-1] += 0.25 * grid[:, 1:]
        votes.append(smooth)
    score = np.sqrt(votes[0] * votes[1])
    if score.max() <= 0:
        return None
    row, column = np.unravel_index(int(np.argmax(score)), score.shape)
    coarse = ((first + column + 0.5) * bin_width, float(rows[row]))
    return _refined(segs, strength, coarse, shape)


def points_at(segs: np.ndarray, point: tuple[float, float]) -> np.ndarray:
    """Whether each segment slants like a lane boundary, lies below ``point`` and runs within
    ``VP_ANGLE`` of the direction from its middle to ``point``."""
    slope, steep = _slopes(segs)
    xv, yv = point
    mid_x, mid_y = (segs[:, 0] + segs[:, 2]) / 2, (segs[:, 1] + segs[:, 3]) / 2
    below = segs[:, 1] > yv
    towards = (mid_x - xv) / np.where(below, mid_y - yv, 1.0)
    angle = np.degrees(np.abs(np.arctan(slope) - np.arctan(towards)))
    return steep & below & (angle <= VP_ANGLE)


def _refined(
    segs: np.ndarray, strength: np.ndarray, coarse: tuple[float, float], shape: tuple[int, int]
) -> tuple[float, float]:
    """The point nearest (least squares weighted by ``strength``, horizontally) to the lines of the
    segments that point at ``coarse``; ``coarse`` when they do not fix one, or fix one outside the
    area a vanishing point may be in."""
    height, width = shape
    near = points_at(segs, coarse)
    slope, _ = _slopes(segs)
    if not ((slope[near] < 0).any() and (slope[near] > 0).any()):
        return coarse
    x1, y1, s = segs[near, 0], segs[near, 1], slope[near]
    weight = np.sqrt(strength[near])
    # each line x = x1 + s·(y - y1) through (xv, yv):  s·yv - xv = s·y1 - x1
    design = np.stack([s, -np.ones_like(s)], axis=1) * weight[:, None]
    (yv, xv), *_ = np.linalg.lstsq(design, (s * y1 - x1) * weight, rcond=None)
    inside = abs(xv - width / 2) <= VANISH_COLUMNS * width
    inside &= VANISH_ROWS[0] * height <= yv <= VANISH_ROWS[1] * height
    return (float(xv), float(yv)) if inside else coarse


def _span(segs: np.ndarray) -> int:
    """How many rows the segments cover together."""
    covered = np.zeros(int(segs[:, 3].max()) + 2, np.int32)
    np.add.at(covered, segs[:, 1].astype(int), 1)
    np.add.at(covered, segs[:, 3].astype(int) + 1, -1)
    return int(np.count_nonzero(np.cumsum(covered)))


def _groups(
    segs: np.ndarray, point: tuple[float, float], width: int, bottom: int
) -> list[tuple[float, np.ndarray]]:
    """The boundaries the segments that point at ``point`` form, each as (x where it meets row
    ``bottom``, index array into ``segs``): segments whose rays from ``point`` through their middles
    meet that row within ``BOUNDARY_GAP`` of one another, covering ``MIN_SPAN`` of the road's rows
    together."""
    near = np.flatnonzero(points_at(segs, point))
    if near.size == 0:
        return []
    xv, yv = point
    mid_x, mid_y = (segs[near, 0] + segs[near, 2]) / 2, (segs[near, 1] + segs[near, 3]) / 2
    at_bottom = xv + (mid_x - xv) * (bottom - yv) / (mid_y - yv)
    order = np.argsort(at_bottom, kind="stable")
    near, at_bottom = near[order], at_bottom[order]
    cuts = np.flatnonzero(np.diff(at_bottom) > BOUNDARY_GAP * width) + 1
    return [
        (float(np.median(xs)), group)
        for group, xs in zip(np.split(near, cuts), np.split(at_bottom, cuts), strict=True)
        if _span(segs[group]) >= MIN_SPAN * (bottom - yv)
    ]


def boundaries(
    segs: np.ndarray, paint: np.ndarray, point: tuple[float, float], width: int, bottom: int
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The candidate boundaries left and right of the bottom centre of an image ``width`` wide, at
    most ``CANDIDATES`` each, nearest the centre first, as index arrays into ``segs``.

    Of the boundaries on one side (``_groups``) closer together at row ``bottom`` than the narrowest
    lane (``LANE_RATIO[0]`` times the bottom's height below the vanishing ``point``), only the one
    with the most paint (its segments' lengths times their mean ``paint`` contrast, summed) is a
    candidate: the others are a seam or a tyre streak beside a line, or a double line's other half.
    """
    centre = (width - 1) / 2
    narrowest = LANE_RATIO[0] * (bottom - point[1])
    strength = _lengths(segs) * paint
    groups = _groups(segs, point, width, bottom)
    candidates: tuple[list[np.ndarray], list[np.ndarray]] = ([], [])
    for right in (False, True):
        kept: list[tuple[float, np.ndarray]] = []
        side = [g for g in groups if (g[0] >= centre) == right]
        for x, group in sorted(side, key=lambda g: -float(strength[g[1]].sum())):
            if all(abs(x - other) >= narrowest for other, _ in kept):
                kept.append((x, group))
        kept.sort(key=lambda g: abs(g[0] - centre))
        candidates[right].extend(group for _, group in kept[:CANDIDATES])
    return candidates


def fit_boundary(segs: np.ndarray, road_rows: float) -> LineFit:
    """The curve x(y) of one boundary's segments (one point per row of each; ``fit_line``'s robust
    fit), a quadratic when they cover ``QUADRATIC_SPAN`` of the ``road_rows`` (from the vanishing
    point to the bottom), else a line."""
    xs, ys = [], []
    for x1, y1, x2, y2 in segs:
        rows = np.arange(math.ceil(y1), math.floor(y2) + 1, dtype=np.float64)
        ys.append(rows)
        xs.append(x1 + (x2 - x1) * (rows - y1) / (y2 - y1))
    degree = 2 if _span(segs) >= QUADRATIC_SPAN * road_rows else 1
    return fit_line(np.concatenate(xs), np.concatenate(ys), degree)


def ego_lane_between(
    left: LineFit, right: LineFit, point: tuple[float, float], shape: tuple[int, int], bottom: int
) -> EgoLane | None:
    """The lane between ``left`` and ``right`` down to row ``bottom`` of an image of ``shape``, or
    None when they cannot bound the ego lane: they must hold the bottom centre between them, meet
    (going up) within ``MEET_TOLERANCE`` of the vanishing ``point`` and in ``VANISH_ROWS``, and the
    lane's width at ``bottom`` over its height below the meeting row must be in ``LANE_RATIO``."""
    height, width = shape
    centre = (width - 1) / 2
    rows = np.arange(bottom, -1, -1, dtype=np.float64)
    gap = right.x_at(rows) - left.x_at(rows)
    if not float(left.x_at(bottom)) < centre < float(right.x_at(bottom)):
        return None
    closed = np.flatnonzero(gap <= 0)
    if closed.size == 0:
        return None
    meet = float(rows[closed[0]])
    if not VANISH_ROWS[0] * height <= meet <= VANISH_ROWS[1] * height:
        return None
    if math.hypot(float(left.x_at(meet)) - point[0], meet - point[1]) > MEET_TOLERANCE * width:
        return None
    if not LANE_RATIO[0] <= gap[0] / (bottom - meet) <= LANE_RATIO[1]:
        return None
    return EgoLane(left, right, int(meet) + 1, bottom, shape, point)


def find_ego_lane(segs: np.ndarray, paint: np.ndarray, shape: tuple[int, int], bottom: int) -> EgoLane | None:
    """The ego lane of an image of ``shape`` (H, W) from its marking segments (N, 4) and their mean
    ``paint`` contrast (N,), down to row ``bottom``; None when nothing plausible is found: the pairs
    of candidate boundaries are tried nearest the centre first, the first plausible one wins."""
    if segs.shape[0] < 2:
        return None
    point = vanishing_point(segs, paint, shape)
    if point is None:
        return None
    sides = boundaries(segs, paint, point, shape[1], bottom)
    fits: dict[tuple[int, int], LineFit] = {}

    def fit(side: int, index: int) -> LineFit:  # each boundary fitted once, when first tried
        if (side, index) not in fits:
            fits[side, index] = fit_boundary(segs[sides[side][index]], bottom - point[1])
        return fits[side, index]

    pairs = itertools.product(range(len(sides[0])), range(len(sides[1])))
    for i, j in sorted(pairs, key=lambda pair: (sum(pair), pair)):
        lane = ego_lane_between(fit(0, i), fit(1, j), point, shape, bottom)
        if lane is not None:
            return lane
    return None
