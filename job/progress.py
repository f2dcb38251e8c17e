"""Progress of a job: a bar on a terminal, plain periodic log lines otherwise, nothing when quiet."""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO


def _bar(total: int, stream: TextIO) -> Any:
    from tqdm import tqdm  # a terminal's bar only

    return tqdm(total=total, unit="frame", file=stream, dynamic_ncols=True, smoothing=0.1)


class Progress:
    """Counts frames done against ``total``; ``mode`` is ``auto``, ``bar``, ``log`` or ``quiet``."""

    def __init__(self, total: int, mode: str = "auto", every_s: float = 30.0, stream: TextIO | None = None):
        self.stream = stream or sys.stderr
        if mode == "auto":
            mode = "bar" if self.stream.isatty() else "log"
        self.mode, self.total, self.every_s = mode, total, every_s
        self.done = 0
        #: What else to say with the count (a fleet's drives done), kept on the bar and in log lines.
        self.note = ""
        self._start = self._last = time.monotonic()
        self._bar = _bar(total, self.stream) if mode == "bar" else None

    def update(self, n: int = 1) -> None:
        self.done += n
        if self._bar is not None:
            self._bar.update(n)
        elif self.mode == "log":
            now = time.monotonic()
            if now - self._last >= self.every_s:
                self._last = now
                self.log(self.line())

    def set_note(self, note: str) -> None:
        self.note = note
        if self._bar is not None:
            self._bar.set_postfix_str(note)

    def line(self) -> str:
        """``done/total frames, rate, time left`` (and the note) as one line."""
        elapsed = max(time.monotonic() - self._start, 1e-9)
        rate = self.done / elapsed
        left = (self.total - self.done) / rate if rate > 0 and self.total >= self.done else float("nan")
        left_text = "?" if left != left else f"{left:.0f} s"
        note = f", {self.note}" if self.note else ""
        return f"{self.done}/{self.total} frames, {rate:.2f} frames/s, {left_text} left{note}"

    def log(self, message: str) -> None:
        """A line for the user (suppressed when quiet)."""
        if self.mode == "quiet":
            return
        if self._bar is not None:
            self._bar.write(message, file=self.stream)
        else:
            print(message, file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        elif self.mode == "log" and self.done:
            self.log(self.line())
