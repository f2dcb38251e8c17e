"""The project's cache folder: generated drives (the demo) and the networks built for a runtime."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    """``$ROADCONF_CACHE``, else ``$XDG_CACHE_HOME/roadconf`` (``~/.cache/roadconf``)."""
    env = os.environ.get("ROADCONF_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "roadconf"
