"""The temporally fused confidence map (the paper's future work): C_T(t) = α·C_M(t) + (1 − α)·C_T(t−1).

Per topic, in the order of the frames. It assumes the view changes slowly between frames (no
ego-motion warp: the map of the previous frame is blended where it was, so a fast turn smears it);
odometry or GPS in the bag would let the previous map be warped into the current view first. The
blend restarts (C_T = C_M) at a gap in time of more than ``reset_periods`` frame periods (the median
of the recent intervals) and at a new source; a frame without a map leaves the state as it was.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Recent frame intervals the typical period is the median of.
_PERIODS_KEPT = 8


@dataclass(frozen=True, slots=True)
class TemporalState:
    """One topic's blend so far: C_T of its last frame with a map, that frame's time and the recent
    intervals between frames (ns)."""

    confidence: np.ndarray | None = None
    time_ns: int | None = None
    intervals: tuple[int, ...] = ()


def _gap(state: TemporalState, time_ns: int, reset_periods: float) -> bool:
    if state.time_ns is None or state.confidence is None:
        return True
    interval = time_ns - state.time_ns
    if interval < 0:
        return True
    if not state.intervals:
        return False
    return interval > reset_periods * float(np.median(state.intervals))


def blend(
    state: TemporalState, confidence: np.ndarray, time_ns: int, alpha: float, reset_periods: float
) -> tuple[np.ndarray, TemporalState]:
    """C_T of a frame with map ``confidence`` (float in [0, 1]) at ``time_ns`` (read-only: the state's
    own), and the state after it."""
    current = np.asarray(confidence, np.float32)
    restart = _gap(state, time_ns, reset_periods) or state.confidence.shape != current.shape  # type: ignore[union-attr]
    if restart:
        temporal = current.copy()
    else:
        temporal = alpha * current + (1.0 - alpha) * state.confidence  # type: ignore[operator]
        np.clip(temporal, 0.0, 1.0, out=temporal)
    intervals = state.intervals
    if state.time_ns is not None and time_ns >= state.time_ns and not restart:
        intervals = (*intervals, time_ns - state.time_ns)[-_PERIODS_KEPT:]
    elif restart:
        intervals = ()
    temporal = temporal.astype(np.float32, copy=False)
    temporal.flags.writeable = False  # the state's own map, returned without a copy: read it only
    return temporal, TemporalState(temporal, time_ns, intervals)
