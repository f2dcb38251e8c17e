"""What the terminal says while a checkpoint's OpenVINO model is built: the first run with a new
checkpoint converts it with torch, which takes long on a small machine (``benchmarks/RESULTS.md``),
and a silent minute looks like a hang.

At once: what is being built, where it is kept, and that it happens once per checkpoint; then the
seconds so far (in place on a terminal, a line every ``PIPE_EVERY_S`` otherwise); then how long it
took. Nothing with ``--quiet``.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from common.cache import cache_dir

#: Seconds between the lines said while building, where stderr is not a terminal.
PIPE_EVERY_S = 15.0


@contextmanager
def building_notice(what: str, checkpoint: Path, quiet: bool) -> Iterator[None]:
    """Say that ``what``'s model (of ``checkpoint``) is being built, while the body builds it."""
    if quiet:
        yield
        return
    err = sys.stderr
    folder = cache_dir() / "models"
    print(
        f"building the OpenVINO model of {what} ({checkpoint.name}): once per checkpoint, kept in "
        f"{folder} for every later run",
        file=err,
        flush=True,
    )
    tty = err.isatty()
    done = threading.Event()
    t0 = time.monotonic()

    def tick() -> None:
        while not done.wait(1.0 if tty else PIPE_EVERY_S):
            elapsed = time.monotonic() - t0
            print(
                f"\r  building {what}: {elapsed:.0f} s" if tty else f"  building {what}: {elapsed:.0f} s",
                end="" if tty else "\n",
                file=err,
                flush=True,
            )

    ticker = threading.Thread(target=tick, name="build-notice", daemon=True)
    ticker.start()
    try:
        yield
    finally:
        done.set()
        ticker.join()
        print(
            f"{chr(13) if tty else ''}  built {what}'s model in {time.monotonic() - t0:.1f} s",
            file=err,
            flush=True,
        )
