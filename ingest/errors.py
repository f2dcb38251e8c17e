"""Exceptions of the ingest stage.

``IngestError`` is for whole-input problems: its text is one sentence that names the path and what is
wrong, meant to be printed as is (``str(err)``) by a command line before exiting non-zero.
``FrameError`` is internal to decoding: it turns into a ``Frame`` record with a status, never reaches
the user as an exception.
"""

from __future__ import annotations


class IngestError(Exception):
    """An input that cannot be read at all (missing, not a bag, no image topic, ...)."""

    def __init__(self, message: str, path: str | None = None) -> None:
        super().__init__(message)
        self.path = path


class InputChangedError(IngestError):
    """An input changed under the reader (gone, replaced, cut short): what it fails to read then is not
    a property of the recording, so it stops the job (resumable once the input is back) rather than
    becoming rows."""


class IngestConfigError(IngestError, ValueError):
    """An ingest setting that makes no sense (negative stride, window ending before it starts, ...)."""


class FrameError(Exception):
    """One message could not be turned into an image; carries the status kind and what was known."""

    def __init__(
        self,
        status: str,
        message: str,
        *,
        stamp_ns: int = 0,
        encoding: str = "",
        width: int = 0,
        height: int = 0,
    ) -> None:
        super().__init__(message)
        self.status = status
        self.stamp_ns = stamp_ns
        self.encoding = encoding
        self.width = width
        self.height = height
