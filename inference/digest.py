"""A checkpoint file's sha256, computed once per process: every place that names a checkpoint by its
digest (the model cache's key, ``ModelInfo``, a fleet worker's networks) asks here.

The digest is kept per file as it is on disk (its resolved path, size and modification time): a file
rewritten since is hashed again.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_known: dict[tuple[str, int, int], str] = {}


def _key(path: Path) -> tuple[str, int, int]:
    st = path.stat()
    return (os.path.realpath(path), st.st_size, st.st_mtime_ns)


def file_sha256(path: Path | str) -> str:
    """The sha256 (hex) of the file at ``path`` as it is now (never remembered: what checks a file that
    may have changed, as the model cache does); ``OSError`` when it cannot be read."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            digest.update(chunk)
    return digest.hexdigest()


def sha256_of(path: Path | str, data: bytes | None = None) -> str:
    """The sha256 (hex) of the file at ``path`` (``data``: its bytes, when the caller has read them);
    ``OSError`` when it cannot be read."""
    path = Path(path)
    key = _key(path)
    if key not in _known:
        _known[key] = file_sha256(path) if data is None else hashlib.sha256(data).hexdigest()
    return _known[key]
