"""The demo drive: a short synthetic ATLASCAR2-style recording that ``run_batch.py`` processes when it is
given no input, so a fresh checkout shows the whole job before any real drive or checkpoint is at hand."""

from __future__ import annotations

from pathlib import Path

from common.cache import cache_dir

DEMO_SEED = 7
DEMO_FRAMES = 45  # 3 s at the Flea3's 15 fps
DEMO_SIZE = (1280, 720)
#: How the demo drive's file name starts (the job tells it from a real drive by it).
DEMO_DRIVE_PREFIX = "demo_drive_seed"


def demo_drive(directory: Path | None = None) -> Path:
    """The demo drive's bag, generated on first use (deterministic from its seed, written atomically)."""
    directory = directory or cache_dir()
    path = directory / f"{DEMO_DRIVE_PREFIX}{DEMO_SEED}_{DEMO_FRAMES}f_{DEMO_SIZE[0]}x{DEMO_SIZE[1]}.bag"
    if not path.is_file():
        from synthetic.bag import write_drive  # the generator, only when the drive is made

        directory.mkdir(parents=True, exist_ok=True)
        write_drive(path, DEMO_FRAMES, DEMO_SEED, DEMO_SIZE)
    return path
