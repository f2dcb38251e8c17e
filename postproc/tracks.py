"""Lane tracks: each lane line keeps an id from frame to frame while it is seen.

Frame to frame, the lines (as fitted curves x(y) in the camera image's pixels) are associated with the
tracks alive by the mean horizontal distance between the curves over the rows both cover, where both
are inside the image (a line that leaves the image through its side has no x below that row: the
curve extended beyond it would be a guess, and two guesses differ by much more than two sightings of one
line), solved as an assignment (the least total distance) and gated: a pair further apart than
``PostprocConfig.track_gate`` × the image's width, or sharing less than ``_MIN_SHARED`` of the
image's height, is no match. A track not matched survives ``track_max_missed`` frames (a line hidden
by a car, a missed detection) and keeps its last curve; a line not matched starts a new track with
the next id.
Pure functions over a ``TrackState``, so that a caller carries the state explicitly (per topic, in
the order of the frames).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from postproc.assignment import least_cost_assignment
from postproc.config import PostprocConfig
from postproc.lane_fit import LineFit


@dataclass(frozen=True, slots=True)
class Track:
    """A track alive: its id, the curve it was last seen with and how many frames ago that was."""

    track_id: int
    fit: LineFit
    missed: int = 0


@dataclass(frozen=True, slots=True)
class TrackState:
    """The tracks alive on one topic and the next id to give."""

    tracks: tuple[Track, ...] = ()
    next_id: int = 0


#: Rows the curves are compared at, spread over the rows both cover.
_SAMPLES = 16
#: The least part of the image's height two curves must share to be compared (rows near the horizon,
#: where every line converges, say nothing of which line is which).
_MIN_SHARED = 0.08


def _distances(a: Sequence[LineFit], b: Sequence[LineFit], size: tuple[int, int]) -> np.ndarray:
    """(len(a), len(b)) mean |x_a(y) - x_b(y)| over the rows each pair both covers inside a ``size``
    (width, height) image; ``inf`` for a pair that shares too little. Both ``a`` and ``b`` non-empty."""
    width, height = size
    tops = np.maximum.outer([f.top for f in a], [f.top for f in b])
    bottoms = np.minimum.outer([f.bottom for f in a], [f.bottom for f in b])
    bottoms = np.minimum(bottoms, height - 1.0)
    tops = np.maximum(tops, 0.0)
    u = np.linspace(0.0, 1.0, _SAMPLES)
    rows = tops[..., None] + (bottoms - tops)[..., None] * u  # (A, B, S)
    xa = np.stack([fit.x_at(rows[i]) for i, fit in enumerate(a)])
    xb = np.stack([fit.x_at(rows[:, j]) for j, fit in enumerate(b)], axis=1)
    inside = (xa >= 0) & (xa <= width - 1) & (xb >= 0) & (xb <= width - 1)
    counted = inside.sum(axis=2)
    gap = np.where(inside, np.abs(xa - xb), 0.0).sum(axis=2) / np.maximum(counted, 1)
    shared = (bottoms - tops) * counted / _SAMPLES  # rows shared inside the image, about
    return np.where((shared >= _MIN_SHARED * height) & (counted >= 2), gap, np.inf)


def curve_distance(a: LineFit, b: LineFit, size: tuple[int, int]) -> float:
    """Mean |x_a(y) - x_b(y)| over the rows both cover inside a ``size`` (width, height) image (``inf``
    when they share too little to say)."""
    return float(_distances([a], [b], size)[0, 0])


def track_lines(
    state: TrackState, fits: Sequence[LineFit], size: tuple[int, int], config: PostprocConfig
) -> tuple[list[int], TrackState]:
    """The track id of each of ``fits`` (one frame's lines, in pixels of a ``size`` (width, height)
    image), and the state after this frame."""
    gate = config.track_gate * size[0]
    ids: list[int | None] = [None] * len(fits)
    matched: set[int] = set()
    if state.tracks and fits:
        cost = _distances([t.fit for t in state.tracks], fits, size)
        rows, cols = least_cost_assignment(np.where(cost <= gate, cost, 1e9))
        for r, c in zip(rows, cols, strict=True):
            if cost[r, c] <= gate:
                ids[c] = state.tracks[r].track_id
                matched.add(r)
    next_id = state.next_id
    for k, value in enumerate(ids):
        if value is None:
            ids[k], next_id = next_id, next_id + 1
    alive = [Track(i, f) for i, f in zip(ids, fits, strict=True)]  # type: ignore[arg-type]
    alive += [
        Track(t.track_id, t.fit, t.missed + 1)
        for r, t in enumerate(state.tracks)
        if r not in matched and t.missed < config.track_max_missed
    ]
    return [int(i) for i in ids], TrackState(tuple(alive), next_id)  # type: ignore[arg-type]
