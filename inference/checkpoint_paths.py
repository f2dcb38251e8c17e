"""What is said of a checkpoint path that names no file: the closest checkpoint beside it, if any (a
misspelt ``--enet-weights ../shared/models/enet_cityscape.pth``). Imports no torch: a warm start reads
the model cache without it."""

from __future__ import annotations

import difflib
from pathlib import Path

#: The suffixes of the checkpoints a "did you mean" may name.
SUFFIXES = (".pth", ".pt", ".ckpt", ".bin")


def missing_checkpoint(p: Path) -> str:
    """The sentence for a checkpoint path that does not exist, naming the closest one beside it."""
    return f"checkpoint {p} does not exist{_did_you_mean(Path(p))}."


def _did_you_mean(p: Path) -> str:
    try:
        names = [c.name for c in p.parent.iterdir() if c.suffix in SUFFIXES and c.is_file()]
    except OSError:
        return ""
    close = difflib.get_close_matches(p.name, names, n=1, cutoff=0.6)
    return f"; did you mean {p.parent / close[0]}?" if close else ""
