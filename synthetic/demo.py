"""The demo drive: a short synthetic ATLASCAR2-style recording that ``run_batch.py`` processes when it is
given no input, so a fresh checkout shows the whole job before any real drive or checkpoint is at hand.

Its truth lies beside it (``truth_dir_for``: per frame the exact road, classes and lanes, as
``synthetic.bag`` writes them), so that ``roadconf eval road`` can score the demo job's maps."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from common.cache import cache_dir

DEMO_SEED = 7
DEMO_FRAMES = 45  # 3 s at the Flea3's 15 fps
DEMO_SIZE = (1280, 720)
#: How the demo drive's file name starts (the job tells it from a real drive by it).
DEMO_DRIVE_PREFIX = "demo_drive_seed"


def truth_dir_for(bag: Path | str) -> Path:
    """Where a synthetic drive's truth lies: ``NAME_truth/`` beside ``NAME.bag``."""
    bag = Path(bag)
    return bag.with_name(f"{bag.stem}_truth")


def demo_drive(directory: Path | None = None) -> Path:
    """The demo drive's bag, generated on first use (deterministic from its seed, written atomically),
    with its truth beside it (made without touching a bag that exists: a job of it stays resumable)."""
    directory = directory or cache_dir()
    path = directory / f"{DEMO_DRIVE_PREFIX}{DEMO_SEED}_{DEMO_FRAMES}f_{DEMO_SIZE[0]}x{DEMO_SIZE[1]}.bag"
    truth = truth_dir_for(path)
    if path.is_file() and truth.is_dir():
        return path
    from synthetic.bag import DESCRIPTION, write_drive  # the generator, when the drive or its truth is made

    directory.mkdir(parents=True, exist_ok=True)
    work = directory / f".{path.stem}.{os.getpid()}.tmp"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    try:
        made = write_drive(work / path.name, DEMO_FRAMES, DEMO_SEED, DEMO_SIZE, truth_dir=work / truth.name)
        described = work / truth.name / DESCRIPTION  # the drive it describes: where it lies, not where made
        described.write_text(described.read_text().replace(json.dumps(str(made.path)), json.dumps(str(path))))
        if not path.is_file():
            os.replace(made.path, path)
        if not truth.is_dir():
            try:
                os.replace(work / truth.name, truth)
            except OSError:  # another process made it meanwhile: theirs is the same
                if not truth.is_dir():
                    raise
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return path
