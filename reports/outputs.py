"""``DriveOutputs``: both per-frame outputs of a run (``frames.parquet`` and ``annotated.mcap``) behind one
``write(record)``, optionally on a writer thread so PNG/JPEG encoding and writing overlap with the networks.

The queue to the thread is bounded, so a slow disk slows the job down instead of filling memory.
An error on the thread is raised (as a ``ReportsError``) by the next ``write`` or by ``close``; the files
are then left readable under their ``.partial`` names. A record handed to ``write`` is read later on the
thread: its arrays must not be changed afterwards (the job makes new arrays per frame anyway).
"""

from __future__ import annotations

import queue
import threading
from collections import Counter
from pathlib import Path
from types import TracebackType

from reports.config import ReportsConfig
from reports.encoding import EncodedFrame, encode_frame
from reports.errors import ReportsError
from reports.layout import ANNOTATED_MCAP, FRAMES_PARQUET
from reports.mcap_writer import McapAnnotatedWriter
from reports.parquet_writer import ParquetFramesWriter
from reports.records import FrameRecord

_STOP = object()


class DriveOutputs:
    """``with DriveOutputs(out_dir) as out: out.write(record)``; ``close()`` returns the files' paths."""

    def __init__(
        self,
        out_dir: Path | str,
        config: ReportsConfig | None = None,
        *,
        background: bool = True,
        queue_size: int = 16,
        frames_name: str = FRAMES_PARQUET,
        mcap_name: str = ANNOTATED_MCAP,
        drive: str = "",
    ) -> None:
        self.config = config or ReportsConfig()
        self.out_dir = Path(out_dir)
        #: Records written per status (``ok`` or an error kind).
        self.status_counts: Counter[str] = Counter()
        #: Records whose lane pixels were over the mean-shift cap (sampled, see ``cluster_capped``).
        self.cluster_capped = 0
        self._parquet = ParquetFramesWriter(self.out_dir / frames_name, self.config, drive)
        try:
            self._mcap = McapAnnotatedWriter(self.out_dir / mcap_name, self.config)
        except BaseException:
            self._parquet.abort()
            self._parquet.partial_path.unlink(missing_ok=True)
            raise
        self._error: BaseException | None = None
        self._queue: queue.Queue[object] | None = None
        self._thread: threading.Thread | None = None
        self._closed = False
        if background:
            self._queue = queue.Queue(maxsize=queue_size)
            self._thread = threading.Thread(target=self._run, name="roadconf-writer", daemon=True)
            self._thread.start()

    def _write_now(self, item: FrameRecord | EncodedFrame) -> None:
        encoded = item if isinstance(item, EncodedFrame) else encode_frame(item, self.config)
        self._parquet.write_row(encoded.row)
        self._mcap.write_messages(encoded.messages)

    def _run(self) -> None:
        assert self._queue is not None
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            if self._error is None:
                try:
                    self._write_now(item)  # type: ignore[arg-type]
                except BaseException as exc:  # kept and raised on the caller's thread
                    self._error = exc

    def _raise_pending(self) -> None:
        """Raise the writer thread's error; it stays set, so every later call fails the same way."""
        exc = self._error
        if exc is None:
            return
        message = str(exc) if isinstance(exc, ReportsError) else f"writing the outputs failed: {exc}"
        raise ReportsError(message) from exc

    def write(self, item: FrameRecord | EncodedFrame) -> None:
        """Queue (or write) one frame's row and MCAP messages: a record, encoded on the writer thread, or
        one encoded already (``reports.encoding.encode_frame``, e.g. in a worker process)."""
        self._raise_pending()
        if self._closed:
            raise ReportsError(f"the outputs in {self.out_dir} are already closed")
        self.status_counts[item.status] += 1
        self.cluster_capped += (
            item.cluster_capped if isinstance(item, EncodedFrame) else bool(item.ok and item.cluster_capped)
        )
        if self._queue is None:
            self._write_now(item)
        else:
            self._queue.put(item)

    def _drain(self) -> None:
        if self._thread is not None and self._queue is not None:
            self._queue.put(_STOP)
            self._thread.join()
            self._thread = None

    def close(self) -> dict[str, Path]:
        """Finish both files under their final names; raises if any write failed."""
        if self._closed:
            return {"frames": self._parquet.path, "mcap": self._mcap.path}
        self._closed = True
        self._drain()
        if self._error is not None:
            self._parquet.abort()
            self._mcap.abort()
            self._raise_pending()
        return {"frames": self._parquet.close(), "mcap": self._mcap.close()}

    def abort(self) -> None:
        """Stop writing: both files are finished readable under their ``.partial`` names."""
        if self._closed:
            return
        self._closed = True
        self._drain()
        try:
            self._parquet.abort()
        finally:
            self._mcap.abort()

    def discard(self) -> None:
        """Stop writing and delete both unfinished files (a unit of a job that is redone on resume)."""
        try:
            if not self._closed:
                self.abort()
        except (ReportsError, OSError):
            pass  # the files are deleted anyway; the error that stopped the writing is the one reported
        finally:
            self._parquet.partial_path.unlink(missing_ok=True)
            self._mcap.partial_path.unlink(missing_ok=True)

    @property
    def message_count(self) -> int:
        """MCAP messages written so far."""
        return self._mcap.messages_written

    @property
    def time_range(self) -> tuple[int, int] | None:
        """Smallest and largest MCAP log time written so far."""
        return self._mcap.time_range

    def __enter__(self) -> DriveOutputs:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
