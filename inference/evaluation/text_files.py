"""A benchmark's text file (a label file, a list, a lane file) read whole, or one clear sentence why not."""

from __future__ import annotations

from pathlib import Path

from inference.evaluation.errors import EvaluationError


def read_text(path: Path) -> str:
    """The UTF-8 text of ``path`` (``EvaluationError`` when it is missing, unreadable or not text)."""
    if not path.is_file():
        raise EvaluationError(f"{path} does not exist or is not a file.")
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise EvaluationError(f"{path} cannot be read as text ({type(exc).__name__}).") from None
