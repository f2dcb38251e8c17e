"""The lane count with hysteresis: a lane missing from one frame is not a new count.

A lane line hidden by a car or missed by the network for a frame or two leaves its lane out of that
frame's count, though its track (``postproc.tracks``) lives on unseen for ``track_max_missed`` frames.
The held count follows the frame's count only once a new count has lasted as long as a track outlives
its line, ``track_max_missed + 1`` frames in a row; until then it keeps the count it had. Pure
functions over a ``CountState``, carried per topic in the order of the frames, as the tracks are.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class CountState:
    """The count held, and a different count seen ``streak`` frames in a row (``candidate``)."""

    held: int | None = None
    candidate: int | None = None
    streak: int = 0


def hold_count(state: CountState, count: int, frames: int) -> tuple[int, CountState]:
    """The held lane count of a frame whose own count is ``count``, a change being taken once it has
    lasted ``frames`` frames in a row (1: no hysteresis), and the state after it."""
    if state.held is None or count == state.held:
        return count, CountState(count)
    streak = state.streak + 1 if count == state.candidate else 1
    if streak >= frames:
        return count, CountState(count)
    return state.held, CountState(state.held, count, streak)
