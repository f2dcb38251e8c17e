"""A command's one progress line (``frames: 12/40``): redrawn in place on a terminal; in a pipe or a log
a line of its own now and then and at the end, never run together (``frames: 1/10frames: 2/10``)."""

from __future__ import annotations

import sys
import time
from typing import TextIO

#: Seconds between the lines written where the stream is not a terminal.
EVERY_S = 10.0


class ProgressLine:
    """``show(done, total)`` as often as wanted; ``end()`` once (see the module docstring)."""

    def __init__(self, what: str, stream: TextIO | None = None) -> None:
        self.what, self.stream = what, stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last = float("-inf")
        self._shown = self._pending = ""
        self._open = False

    def show(self, done: int, total: int | None = None) -> None:
        text = f"{self.what}: {done}/{total}" if total is not None else f"{self.what}: {done}"
        finished = total is not None and done >= total
        if self.tty:
            print(f"\r{text}", end="", file=self.stream, flush=True)
            self._open = True
            if finished:
                self.end()
            return
        now = time.monotonic()
        if finished or now - self._last >= EVERY_S:
            print(text, file=self.stream, flush=True)
            self._last, self._shown = now, text
        self._pending = text

    def end(self) -> None:
        """The line ended: on a terminal its newline; elsewhere the last figure, unless it was written."""
        if self.tty:
            if self._open:
                print(file=self.stream, flush=True)
                self._open = False
        elif self._pending != self._shown:
            print(self._pending, file=self.stream, flush=True)
            self._shown = self._pending
