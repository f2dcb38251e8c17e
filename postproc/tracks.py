"""Lane tracks: each lane line keeps an id from frame to frame while it is seen.

Frame to frame, the lines (as fitted curves x(y) in the camera image's pixels) are associated with the
tracks alive by the mean horizontal distance between the curves over the lower half of the image (the
rows nearest the car, where lines are long and sure), solved as an assignment (the least total
distance) and gated: a pair further apart than ``PostprocConfig.track_gate`` × the image's width
is no match. A track not matched survives ``track_max_missed`` frames (a line hidden by a car, a
missed detection) and keeps its last curve; a line not matched starts a new track with the next id.
Pure functions over a ``TrackState``, so that a caller carries the state explicitly (per topic, in
the order of the frames).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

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


#: Rows of the lower half the curves are compared at.
_SAMPLES = 16


def _lower_half(fits: Sequence[LineFit], height: int) -> np.ndarray:
    """(len(fits), _SAMPLES) x of each curve on rows spread over the lower half of the image (curves
    extended along their end tangents where they stop short)."""
    rows = np.linspace(height / 2, height - 1, _SAMPLES)
    return np.stack([fit.x_at(rows) for fit in fits])


def curve_distance(a: LineFit, b: LineFit, height: int) -> float:
    """Mean |x_a(y) - x_b(y)| over the lower half of an image ``height`` rows tall."""
    xa, xb = _lower_half([a, b], height)
    return float(np.mean(np.abs(xa - xb)))


def track_lines(
    state: TrackState, fits: Sequence[LineFit], size: tuple[int, int], config: PostprocConfig
) -> tuple[list[int], TrackState]:
    """The track id of each of ``fits`` (one frame's lines, in pixels of a ``size`` (width, height)
    image), and the state after this frame."""
    width, height = size
    gate = config.track_gate * width
    ids: list[int | None] = [None] * len(fits)
    matched: set[int] = set()
    if state.tracks and fits:
        tracked, seen = _lower_half([t.fit for t in state.tracks], height), _lower_half(fits, height)
        cost = np.abs(tracked[:, None, :] - seen[None, :, :]).mean(axis=2)
        rows, cols = linear_sum_assignment(np.where(cost <= gate, cost, 1e9))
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
