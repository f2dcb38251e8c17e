"""One process per output folder: an exclusive lock held on the folder for a job's whole life.

Two processes writing one ``--out`` (a job and a ``--resume`` of it, two fleets) would overwrite each
other's part files and progress. The first takes the lock; a second is refused at once with who holds
it (process, host, start time, command line), never made to wait. The lock is the operating system's
(``fcntl.flock``), so it is released when its holder dies however it dies, ``kill -9`` included.

On a local file system the lock is on the folder itself, and who holds it is read from the kernel's
table of locks (``/proc/locks``): nothing is written into the folder. Where a folder cannot be
locked so (Linux's NFS client carries ``flock`` to the server as a POSIX lock, which a folder opened
for reading cannot take), the lock is on a file in it, ``.lock``, holding its holder's description;
one left by a process that was killed is no obstacle (its lock went with it).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType

#: The lock file, where the folder itself cannot be locked (NFS).
LOCK_NAME = ".lock"
_BUSY = (errno.EACCES, errno.EAGAIN, errno.EWOULDBLOCK)


class FolderBusy(Exception):
    """Another process holds the folder's lock: one sentence saying who."""


def _started(pid: int) -> float | None:
    """When process ``pid`` started (epoch s), from ``/proc``; None when it cannot be told."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        ticks = int(fields[19])  # starttime, in clock ticks after boot
        boot = next(
            int(line.split()[1])
            for line in Path("/proc/stat").read_text().splitlines()
            if line.startswith("btime")
        )
        return boot + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError, StopIteration):
        return None


def _command(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        return ""


def _describe(pid: int, host: str, started: float | None, command: str) -> str:
    when = "" if started is None else f", started {datetime.fromtimestamp(started, UTC):%Y-%m-%d %H:%M} UTC"
    return f"process {pid} on {host}{when}" + (f": {command}" if command else "")


def _holder_of(fd: int) -> str:
    """Who holds the ``flock`` on the file open as ``fd`` (this host's), from ``/proc/locks``."""
    st = os.fstat(fd)
    inode = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    try:
        lines = Path("/proc/locks").read_text().splitlines()
    except OSError:
        return "another process"
    for line in lines:
        parts = line.split()
        if len(parts) >= 6 and parts[1] == "FLOCK" and parts[5] == inode and parts[4].isdigit():
            pid = int(parts[4])
            if pid > 0:
                return _describe(pid, socket.gethostname(), _started(pid), _command(pid))
    return "another process"


def _holder_in(path: Path) -> str:
    """Who holds the lock, from what its holder wrote in the lock file."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return _describe(int(data["pid"]), str(data["host"]), float(data["started"]), str(data["command"]))
    except (OSError, ValueError, KeyError, TypeError):
        return "another process"


class FolderLock:
    """The exclusive lock of ``folder`` (created if missing), held until ``release`` (or the ``with``
    block's end); raises ``FolderBusy`` when another process holds it, ``OSError`` when the folder
    cannot be made."""

    def __init__(self, folder: Path | str, what: str = "output directory") -> None:
        self.folder, self.what = Path(folder), what
        self.created_folder = not self.folder.exists()
        self.folder.mkdir(parents=True, exist_ok=True)
        self.lock_file: Path | None = None
        self._fd: int | None = None
        fd = os.open(self.folder, os.O_RDONLY | os.O_DIRECTORY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in _BUSY:
                holder = _holder_of(fd)
                os.close(fd)
                raise self._busy(holder) from None
            os.close(fd)  # a folder this file system cannot lock: a lock file in it
            self._lock_file()
            return
        self._fd = fd

    def _busy(self, holder: str) -> FolderBusy:
        return FolderBusy(
            f"the {self.what} {self.folder} is in use by {holder}; wait for it to end, or choose another "
            "--out"
        )

    def _lock_file(self) -> None:
        path = self.folder / LOCK_NAME
        while self._fd is None:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno not in _BUSY:
                    raise
                raise self._busy(_holder_in(path)) from None
            try:
                same = os.fstat(fd).st_ino == os.stat(path).st_ino
            except FileNotFoundError:
                same = False
            if not same:  # its holder removed the file between our open and our lock: again
                os.close(fd)
                continue
            self._fd, self.lock_file = fd, path
        record = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": time.time(),
            "command": " ".join(sys.argv) or sys.executable,
        }
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, (json.dumps(record) + "\n").encode("utf-8", "surrogateescape"), 0)

    def release(self) -> None:
        """Release the lock (idempotent); a lock file is removed first."""
        if self._fd is None:
            return
        if self.lock_file is not None:
            with contextlib.suppress(OSError):
                self.lock_file.unlink()
        os.close(self._fd)  # closing the descriptor releases the lock
        self._fd = None

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.release()
