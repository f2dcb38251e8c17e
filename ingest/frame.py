"""The frame record every later stage consumes, and the unit of work that groups frames."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class Frame:
    """One image message: where it came from, when, and its pixels as BGR uint8.

    ``image`` is ``None`` exactly when ``status != "ok"``; ``error`` then says why.
    ``width``, ``height`` and ``encoding`` are those of the message as recorded (0/"" if unknown).
    """

    source: str
    topic: str
    index: int
    stamp_ns: int
    log_time_ns: int
    encoding: str
    width: int
    height: int
    image: np.ndarray | None
    status: str = "ok"
    error: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@dataclass(frozen=True, slots=True)
class WorkUnit:
    """A contiguous range of frames of one topic of one source: ``[start, stop)`` frame indices."""

    source: str
    topic: str
    start: int
    stop: int
