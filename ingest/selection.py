"""Which messages of a topic a drive hands out: pure index arithmetic over a topic's timeline.

A topic's messages are numbered 0.. in record-time order over the whole topic. A time window keeps
the index range ``[lo, hi)`` whose times fall in it; a stride keeps the indices that are multiples of
``every`` (so indices do not shift when the window moves).
"""

from __future__ import annotations

import numpy as np


def window(times: np.ndarray, start_ns: int | None, stop_ns: int | None) -> tuple[int, int]:
    """Index range ``[lo, hi)`` of the sorted ``times`` within ``[start_ns, stop_ns)``."""
    lo = 0 if start_ns is None else int(np.searchsorted(times, start_ns, side="left"))
    hi = len(times) if stop_ns is None else int(np.searchsorted(times, stop_ns, side="left"))
    return lo, max(lo, hi)


def first_selected(lo: int, every: int) -> int:
    """Smallest multiple of ``every`` at or after ``lo``."""
    return -(-lo // every) * every


def count_selected(lo: int, hi: int, every: int) -> int:
    """How many multiples of ``every`` lie in ``[lo, hi)``."""
    return max(0, -(-hi // every) - -(-lo // every))


def selected(lo: int, hi: int, every: int) -> range:
    """The selected indices of ``[lo, hi)``."""
    return range(first_selected(lo, every), hi, every)


def split(lo: int, hi: int, every: int, max_frames: int | None) -> list[tuple[int, int]]:
    """``[lo, hi)`` cut into consecutive ranges of at most ``max_frames`` selected indices each.

    Ranges without any selected index are left out; each range starts at a selected index.
    """
    if count_selected(lo, hi, every) == 0:
        return []
    if max_frames is None:
        return [(first_selected(lo, every), hi)]
    if max_frames < 1:
        raise ValueError(f"max_frames must be >= 1, got {max_frames}")
    starts = selected(lo, hi, every)[::max_frames]
    return [(s, min(hi, s + max_frames * every)) for s in starts]
