"""A drive's name, from its inputs alone: what a job's settings need before any input is opened."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

#: The ROS1 caller id ``roadconf synth`` records its connections with: a drive so marked is
#: synthetic (the demo checkpoints' own kind of road), whatever its file is called.
SYNTHETIC_CALLERID = "/roadconf_synth"


def drive_name(paths: Sequence[str | Path]) -> str:
    """A drive's name from its inputs: the first one's name without its extension (``campus.bag`` is
    ``campus``, a ROS2 bag or image folder its folder's name)."""
    first = Path(paths[0]) if paths else Path("drive")
    return first.name if first.is_dir() else first.stem
