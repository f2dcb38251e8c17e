"""What every kind of input (bag, MCAP, image folder, video) offers the drive.

A source knows its image topics, the record time of every message of each (its *timeline*, read from
the container's index where it has one), and can stream the raw messages of some topics within a time
range in record-time order. Turning one raw message into pixels is a separate step (``decode``), so
messages skipped by a stride cost no decoding.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """An image topic of a source: its message type and how many messages it has."""

    msgtype: str
    count: int


class RawMessage(NamedTuple):
    """One message as read from its container, not yet decoded.

    ``payload`` is source specific (serialized bytes, an image's index in its folder, a video capture
    positioned on the frame) and only valid until the next message is requested.
    """

    topic: str
    log_time_ns: int
    msgtype: str
    payload: Any


class Decoded(NamedTuple):
    """A decoded message: its header stamp, original encoding and size, and BGR uint8 pixels; ``jpeg``
    the message's own JPEG bytes when they show exactly these pixels (``ingest.decode.passthrough_jpeg``)."""

    stamp_ns: int
    encoding: str
    width: int
    height: int
    image: np.ndarray
    jpeg: bytes | None = None
    frame_id: str = ""


class FileState(NamedTuple):
    """What tells a file apart from what it was: its inode, size and modification time."""

    inode: int
    size: int
    mtime_ns: int


def file_state(path: Path | str) -> FileState | None:
    """The file's state now, ``None`` when it is gone (or cannot be looked at)."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return FileState(st.st_ino, st.st_size, st.st_mtime_ns)


def what_changed(path: Path | str, then: FileState | None, *, growing_ok: bool = True) -> str | None:
    """How the file at ``path`` differs from ``then``, in words, or ``None``. A file that only grew
    (a bag still being recorded) has not changed what was indexed, unless ``growing_ok`` is false."""
    now = file_state(path)
    if then is None or now == then:
        return None
    if now is None:
        return f"{path} is gone"
    if now.inode != then.inode:
        return f"{path} was replaced by another file"
    if now.size < then.size:
        return f"{path} shrank from {then.size} to {now.size} bytes"
    if now.size > then.size:
        return None if growing_ok else f"{path} grew from {then.size} to {now.size} bytes"
    return f"{path} was rewritten (its modification time changed)"


class Source(ABC):
    """One input of a drive. Subclasses fill the attributes in ``__init__`` and raise ``IngestError``."""

    path: str
    """The input path as given; it is ``Frame.source``."""
    kind: str
    """``ros1``, ``ros1_recovered``, ``ros2``, ``mcap``, ``folder``, ``image`` or ``video``."""
    absolute_clock: bool
    """True for recordings (epoch times shared by all ROS inputs); False for folders and videos."""
    start_ns: int
    """Record time of the first message of any topic (the drive's clock starts at the earliest)."""
    topics: dict[str, TopicInfo]
    """Image topics by name."""
    other_topics: dict[str, str]
    """Non-image topics and their types (for error messages and ``info``)."""
    other_counts: dict[str, int] = {}  # noqa: RUF012 (read-only default: no other topic)
    """Messages of each non-image topic, where the container says."""
    warnings: list[str]
    recovered: int | None = None
    """Messages recovered from an unindexed (truncated) bag, ``None`` for intact inputs."""
    storage_id: str | None = None
    """A bag's storage (``sqlite3`` or ``mcap`` for ROS2, as ``ros2 bag info`` says it; ``rosbag v2.0``
    for ROS1); ``None`` for what is not a bag."""
    serialization: str | None = None
    """How a bag's messages are serialized (``cdr`` for ROS2, ``ros1``); ``None`` for what is not a bag."""
    callerids: frozenset[str] = frozenset()
    """The ROS1 caller ids its connections were recorded with (``ingest.naming.SYNTHETIC_CALLERID``
    marks ``roadconf synth``'s); empty for the rest."""

    def __init__(self) -> None:
        self.warnings = []
        self._timelines: dict[str, np.ndarray] = {}
        self._watched: dict[str, FileState | None] = {}

    def watch(self, paths: Iterable[Path | str]) -> None:
        """Remember the state of the files this source reads, for ``changed``."""
        self._watched.update((str(p), file_state(p)) for p in paths)

    def changed(self, raw: RawMessage | None = None) -> str | None:
        """How the input differs from when it was opened (gone, replaced, cut short), or ``None``. A
        read that fails on a changed input is the input changing under the job, not a bad message.
        ``raw`` is the message that failed, when one did (a folder checks that image's file)."""
        for path, then in self._watched.items():
            why = what_changed(path, then)
            if why is not None:
                return why
        return None

    def timeline(self, topic: str) -> np.ndarray:
        """Sorted int64 record times of every message of ``topic`` (cached)."""
        if topic not in self._timelines:
            self._timelines.update(self._load_timelines([topic, *self._uncached()]))
        return self._timelines[topic]

    def _uncached(self) -> list[str]:
        return [t for t in self.topics if t not in self._timelines]

    @abstractmethod
    def _load_timelines(self, topics: Sequence[str]) -> dict[str, np.ndarray]:
        """Record times of the given topics, from an index where possible."""

    @abstractmethod
    def read(self, topics: Sequence[str], start_ns: int, stop_ns: int) -> Iterator[RawMessage]:
        """Messages of ``topics`` with ``start_ns <= log time < stop_ns``, in record-time order."""

    def file_of(self, raw: RawMessage) -> str:
        """The file ``raw`` is read from: the source itself (an image folder names its image's)."""
        return self.path

    @abstractmethod
    def decode(self, raw: RawMessage, max_pixels: int) -> Decoded:
        """Pixels of one message; raises ``FrameError`` when it cannot be decoded."""

    def read_side(self, topic: str) -> Iterator[tuple[int, Any]]:
        """(record time, deserialized message) of a non-image topic (``ingest.side_topics``); none for a
        source that cannot read them (folders, videos, recovered bags)."""
        return iter(())

    def close(self) -> None:  # noqa: B027 - most sources hold nothing open
        """Release open files."""
