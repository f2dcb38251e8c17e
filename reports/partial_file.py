"""A file written under ``<name>.partial`` and given its final name only once it is complete, so a crash
never leaves a file that looks finished but is not."""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import Self

from reports.durable import replace_durably
from reports.errors import ReportsError
from reports.layout import PARTIAL_SUFFIX


class PartialFile:
    """Base of the output writers: ``close`` finishes and renames, ``abort`` finishes and keeps ``.partial``.

    Subclasses call ``_begin`` before they open ``partial_path`` and implement ``_is_open`` and ``_finish``.
    """

    path: Path
    partial_path: Path

    def _begin(self, path: Path | str) -> None:
        """Name the file, and make the ``.partial`` one new: a writer left over with it open (a fleet's
        merge made again elsewhere while the old one still ran) goes on writing into the file it
        opened, unlinked, never into this one."""
        self.path = Path(path)
        self.partial_path = self.path.with_name(self.path.name + PARTIAL_SUFFIX)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.partial_path.unlink(missing_ok=True)

    def _is_open(self) -> bool:
        raise NotImplementedError

    def _finish(self) -> None:
        """Write what is buffered and close the ``.partial`` file (readable from then on)."""
        raise NotImplementedError

    def close(self) -> Path:
        """Finish the file, flush it to the disk and give it its final name."""
        if self._is_open():
            self._finish()
            try:
                replace_durably(self.partial_path, self.path)
            except OSError as exc:
                raise ReportsError(f"cannot write {self.path}: {exc.strerror or exc}") from exc
        return self.path

    def abort(self) -> Path:
        """Finish the file readable but leave it under its ``.partial`` name."""
        if self._is_open():
            self._finish()
        return self.partial_path

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
