"""Where an evaluation writes its predictions: never over what it reads, and never half a file.

A ``--save-predictions`` destination whose files would be the labels, the list or the images is
refused before any work (``EvaluationUsageError``: the command line's exit 2), so that the next
evaluation cannot score a prediction against itself; each file is written under a temporary name and
renamed, so a kill leaves the old file or the new one (``write_atomically``).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable
from pathlib import Path

from evaluation.errors import EvaluationError, EvaluationUsageError


def _real(path: Path) -> str:
    try:
        return os.path.realpath(path)
    except (OSError, ValueError):
        return str(path)


def refuse_holding(destination: Path, root: Path, flag: str) -> None:
    """Raise ``EvaluationUsageError`` when the folder ``destination`` is the dataset's ``root`` or holds
    it: predictions laid out as the dataset would lie among its files."""
    dest, data = _real(destination), _real(root)
    if data == dest or data.startswith(dest.rstrip(os.sep) + os.sep):
        raise EvaluationUsageError(
            f"{flag} {destination} is or holds the dataset's folder {root}; write "
            "the predictions outside the dataset"
        )


def refuse_overwriting(targets: Iterable[Path], read: Iterable[Path], flag: str, what: str) -> None:
    """Raise ``EvaluationUsageError`` when one of ``targets`` (the files ``flag`` would write) is one of
    ``read`` (the ``what`` the evaluation reads: labels, a list, images)."""
    protected = {_real(p): p for p in read}
    for target in targets:
        if _real(target) in protected:
            raise EvaluationUsageError(
                f"{flag} would overwrite {protected[_real(target)]}, one of the {what} it reads; write the "
                "predictions outside the dataset"
            )


def write_atomically(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` (its folders made) through a temporary file beside it, renamed into
    place; ``EvaluationError`` (one sentence) when it cannot be written."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise EvaluationError(f"cannot write {path} ({exc.strerror or type(exc).__name__}).") from None
    return path
