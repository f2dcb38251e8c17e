"""Writing that survives a kill or a power cut: fsync, write-then-rename, and telling a full disk apart.

A file only ever appears under its final name complete: it is written under a temporary name, flushed
to the disk (``fsync``), renamed, and the rename itself made durable by syncing its directory. A
``kill -9`` at any moment therefore leaves either the old state or the new one, never a torn file.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Mapping
from pathlib import Path

#: errno values that mean "no room to write": the disk is full, or the user's quota is.
DISK_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT})
_DISK_FULL_TEXTS = ("No space left on device", "Disk quota exceeded")


def _fsync(fd: int) -> None:
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in (errno.EINVAL, errno.ENOTSUP):  # file systems without fsync
            raise


def fsync_path(path: Path | str) -> None:
    """Flush a file's (or directory's) data to the disk; a no-op where the OS cannot (tmpfs is fine)."""
    flags = os.O_RDONLY | (os.O_DIRECTORY if Path(path).is_dir() else 0)
    fd = os.open(path, flags)
    try:
        _fsync(fd)
    finally:
        os.close(fd)


def replace_durably(tmp: Path | str, dest: Path | str) -> Path:
    """Rename the finished ``tmp`` to ``dest`` so that after a crash ``dest`` is old or new, never torn."""
    tmp, dest = Path(tmp), Path(dest)
    fsync_path(tmp)
    os.replace(tmp, dest)
    fsync_path(dest.parent)
    return dest


def write_bytes_durably(path: Path | str, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file beside it (removed again on failure)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
        return replace_durably(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_files_durably(folder: Path | str, files: Mapping[str, bytes]) -> list[Path]:
    """Write each of ``files`` (name: data) into ``folder`` as ``write_bytes_durably`` writes one, with
    one sync of the folder for all their renames (a report's 20-odd pictures: half the syncs)."""
    folder = Path(folder)
    temporary: list[Path] = []
    try:
        for name, data in files.items():
            temporary.append(folder / f".{name}.{os.getpid()}.tmp")
            with open(temporary[-1], "wb") as f:
                f.write(data)
                f.flush()
                _fsync(f.fileno())
        paths = []
        for tmp, name in zip(temporary, files, strict=True):
            os.replace(tmp, folder / name)
            paths.append(folder / name)
        fsync_path(folder)
        return paths
    except BaseException:
        for tmp in temporary:
            tmp.unlink(missing_ok=True)
        raise


def is_disk_full(exc: BaseException | None) -> bool:
    """Whether ``exc`` or any exception it was raised from says the disk (or quota) is full.

    Writers wrap the ``OSError`` in their own error, and pyarrow reports it as text only, so the whole
    chain and the message are looked at.
    """
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno in DISK_FULL_ERRNOS:
            return True
        if any(text in str(exc) for text in _DISK_FULL_TEXTS):
            return True
        exc = exc.__cause__ or exc.__context__
    return False
