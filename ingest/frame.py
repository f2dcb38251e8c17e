"""The frame records every later stage consumes, and the unit of work that groups frames.

``FrameInfo`` is what identifies an image message and how it decoded; its fields are declared here
once. ``Frame`` adds the pixels; later stages extend ``FrameInfo`` with their results (the job's
``FrameRecord``, the Parquet reader's ``StoredMasks``) rather than copying its fields.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np


@dataclass(frozen=True, slots=True, kw_only=True)
class FrameInfo:
    """One image message: where it came from, when, what it was, and whether it decoded.

    ``width``, ``height`` and ``encoding`` are those of the message as recorded (0/"" if unknown);
    ``status`` is ``"ok"`` or an error kind of ``common.status``, with ``error`` saying why.
    """

    source: str
    topic: str
    index: int
    stamp_ns: int = 0
    log_time_ns: int = 0
    encoding: str = ""
    width: int = 0
    height: int = 0
    status: str = "ok"
    error: str = ""
    #: The message's ``header.frame_id`` (the camera's coordinate frame), "" when it has none.
    frame_id: str = ""
    #: The file the frame was read from: an image folder's image file, the source itself otherwise (a
    #: bag, a video, an image); what a frame is matched to its label by (``evaluation.road_labels``).
    file: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def key(self) -> str:
        """``source|topic|index``: names the frame in messages."""
        return f"{self.source}|{self.topic}|{self.index}"

    def info_fields(self) -> dict[str, Any]:
        """The ``FrameInfo`` fields by name (of a subclass instance too): a later stage's record extends
        a frame as ``Record(**info.info_fields(), ...)``."""
        return {name: getattr(self, name) for name in FRAME_INFO_FIELDS}

    @property
    def info(self) -> FrameInfo:
        """Only the ``FrameInfo`` fields (of a subclass instance too)."""
        return FrameInfo(**self.info_fields())


#: The names of ``FrameInfo``'s fields, in order.
FRAME_INFO_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(FrameInfo))


@dataclass(frozen=True, slots=True, kw_only=True)
class Frame(FrameInfo):
    """A ``FrameInfo`` with its pixels: ``image`` is BGR uint8, ``None`` exactly when ``status != "ok"``;
    ``jpeg`` the message's own JPEG bytes when they show exactly ``image`` (passed through to outputs
    rather than encoded again)."""

    image: np.ndarray | None = None
    jpeg: bytes | None = None


@dataclass(frozen=True, slots=True)
class WorkUnit:
    """A contiguous range of frames of one topic of one source: ``[start, stop)`` frame indices."""

    source: str
    topic: str
    start: int
    stop: int
