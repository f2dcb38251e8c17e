"""A benchmark's text file (a label file, a list, a lane file) read whole, or one clear sentence why not."""

from __future__ import annotations

from pathlib import Path

from evaluation.errors import EvaluationError
from reports.text import shown


def is_file(path: Path) -> bool:
    """Whether ``path`` is a file; False for a path the system refuses (too long, a NUL byte)."""
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def read_text(path: Path) -> str:
    """The UTF-8 text of ``path`` (``EvaluationError`` when it is missing, unreadable or not text)."""
    if not is_file(path):
        raise EvaluationError(f"{shown(path)} does not exist or is not a file.")
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise EvaluationError(f"{shown(path)} cannot be read as text ({type(exc).__name__}).") from None
