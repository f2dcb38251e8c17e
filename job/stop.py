"""Stopping on Ctrl-C or SIGTERM, wherever the signal lands.

Python turns a signal into an exception in whatever the main thread runs at that moment, and some
places swallow it: a weakref callback or a ``__del__`` prints "Exception ignored" and goes on. So the
handlers also record the request, and the job checks it at safe points (each batch, each unit): a
request that was swallowed stops the job there, the way an uninterrupted ``KeyboardInterrupt`` does
(and the swallowed one is not printed as a traceback: it is not an error).
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable
from types import FrameType

_requested = threading.Event()


def _handler(signum: int, frame: FrameType | None) -> None:
    _requested.set()
    raise KeyboardInterrupt


def install() -> Callable[[], None]:
    """Handle SIGINT and SIGTERM as a stop request from now on; returns what puts the old handlers back."""
    _requested.clear()
    previous = {s: signal.signal(s, _handler) for s in (signal.SIGINT, signal.SIGTERM)}
    previous_hook = sys.unraisablehook

    def quiet_about_stops(unraisable: sys.UnraisableHookArgs) -> None:
        if not (unraisable.exc_type is KeyboardInterrupt and _requested.is_set()):
            previous_hook(unraisable)

    sys.unraisablehook = quiet_about_stops

    def restore() -> None:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        sys.unraisablehook = previous_hook

    return restore


def check() -> None:
    """Raise ``KeyboardInterrupt`` if a stop was requested (and perhaps swallowed where it landed)."""
    if _requested.is_set():
        raise KeyboardInterrupt
