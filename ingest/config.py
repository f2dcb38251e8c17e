"""Settings of the ingest stage, in one frozen dataclass, each declared once (``common.settings``)."""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from datetime import UTC, datetime

from common.settings import named, setting
from ingest.errors import IngestConfigError

DEFAULT_MAX_PIXELS = 7680 * 4320
"""8K UHD: no car camera records more, so a bigger image is a corrupt header rather than a frame."""

MAX_WINDOW_S = 1e9
"""Largest ``start_s``/``end_s`` (31 years): any drive is shorter, and its nanoseconds fit an int64."""


#: Where the ingest settings act: every command that reads a drive.
_READS = ("run", "fleet", "info")


def seconds_since_1970(text: str) -> float:
    """``--start-time``: seconds since 1970, or an ISO 8601 date and time (UTC unless it says)."""
    try:
        return float(text)
    except ValueError:
        pass
    try:
        when = datetime.fromisoformat(text)
    except ValueError:
        message = f"{text!r} is neither seconds since 1970 nor an ISO 8601 time"
        raise argparse.ArgumentTypeError(message) from None
    return (when if when.tzinfo else when.replace(tzinfo=UTC)).timestamp()


@dataclass(frozen=True, slots=True)
class IngestConfig:
    """What to read from a drive and how to hand it out.

    Attributes:
        topics: image topics to read; ``None`` reads every image topic (``sensor_msgs/Image`` and
            ``sensor_msgs/CompressedImage``). Image folders and videos have the pseudo-topics
            ``FOLDER_TOPIC`` / ``VIDEO_TOPIC``.
        start_s: start of the time window, seconds from the drive's start (inclusive); ``None`` = from the
            beginning. All ROS inputs share one clock (the drive starts at their earliest message);
            each image folder or video has its own clock starting at 0.
        end_s: end of the time window, seconds from the drive's start (exclusive); ``None`` = to the end.
        every: stride: keep frames whose index is a multiple of ``every`` (indices stay those of the
            full topic, so ``every=2`` gives 0, 2, 4, ...).
        prefetch_batches: depth of the bounded queue between the decode thread and the consumer of
            ``Drive.batches``; peak memory is about ``(prefetch_batches + 2) * batch_size`` frames.
        max_pixels: largest image (width x height) decoded; bigger ones become ``bad_size`` records
            rather than exhausting memory on a corrupt header. Default: 8K UHD (7680 x 4320), more
            than any car camera records; a JPEG or PNG is checked against it from its header, before
            it is decoded.
        folder_fps: frame rate assumed for image folders, which carry no time (stamps = the start time
            + index / fps).
        start_time_s: when the first frame of an image folder or a video was taken, in seconds since
            the epoch (they carry no time); ``None`` = the modification time of its first file, so that
            their frames land on the day they were recorded rather than in 1970.
        order_by_time: put ROS inputs in the order of their first message (split bags passed as a shell
            glob sort ``_10`` before ``_2``); folders and videos follow in the order given.
    """

    topics: tuple[str, ...] | None = setting(
        None,
        flag="--topic",
        aliases=("--topics",),
        repeat=True,
        metavar="TOPIC",
        commands=_READS,
        help="an image topic to read; repeat it or give a comma list (default: every image topic)",
    )
    start_s: float | None = setting(
        None, flag="--start", metavar="S", commands=_READS, help="seconds from the drive's start"
    )
    end_s: float | None = setting(
        None, flag="--end", metavar="S", commands=_READS, help="seconds from the drive's start"
    )
    every: int = setting(
        1, flag="--every", metavar="N", commands=_READS, help="keep every N-th frame of a topic"
    )
    prefetch_batches: int = setting(2, output=False, commands=_READS)
    max_pixels: int = DEFAULT_MAX_PIXELS
    folder_fps: float = 10.0
    start_time_s: float | None = setting(
        None,
        flag="--start-time",
        metavar="TIME",
        parse=seconds_since_1970,
        commands=_READS,
        help="when the first frame of an image folder or video was taken (they carry no time): seconds "
        "since 1970 or an ISO 8601 date and time, e.g. 2026-12-17T09:30:00+00:00 (default: the "
        "modification time of its first file)",
    )
    order_by_time: bool = True

    def __post_init__(self) -> None:
        if self.topics is not None and not isinstance(self.topics, tuple):
            object.__setattr__(self, "topics", tuple(self.topics))
        if self.every < 1:
            raise named(IngestConfigError(f"every must be >= 1, got {self.every}"), "every")
        if self.prefetch_batches < 1:
            raise named(
                IngestConfigError(f"prefetch_batches must be >= 1, got {self.prefetch_batches}"),
                "prefetch_batches",
            )
        if self.max_pixels < 1:
            raise named(IngestConfigError(f"max_pixels must be >= 1, got {self.max_pixels}"), "max_pixels")
        if self.start_time_s is not None and not 0 <= self.start_time_s <= MAX_WINDOW_S * 10:
            message = f"start_time_s must be seconds since 1970, got {self.start_time_s}"
            raise named(IngestConfigError(message), "start_time_s")
        if not (math.isfinite(self.folder_fps) and self.folder_fps > 0):
            raise named(
                IngestConfigError(f"folder_fps must be a number > 0, got {self.folder_fps}"), "folder_fps"
            )
        for name in ("start_s", "end_s"):
            value = getattr(self, name)
            if value is not None and not 0 <= value <= MAX_WINDOW_S:  # NaN fails this too
                message = f"{name} must be a number of seconds from 0 to {MAX_WINDOW_S:g}, got {value}"
                raise named(IngestConfigError(message), name)
        if self.start_s is not None and self.end_s is not None and self.end_s <= self.start_s:
            raise named(
                IngestConfigError(f"end_s ({self.end_s}) must be after start_s ({self.start_s})"),
                "end_s",
                "start_s",
            )

    @property
    def start_ns(self) -> int | None:
        """Window start as nanoseconds from the drive's start."""
        return None if self.start_s is None else round(self.start_s * 1e9)

    @property
    def end_ns(self) -> int | None:
        """Window end as nanoseconds from the drive's start."""
        return None if self.end_s is None else round(self.end_s * 1e9)


FOLDER_TOPIC = "/images"
"""Pseudo-topic of frames read from an image folder or a single image file."""

VIDEO_TOPIC = "/video"
"""Pseudo-topic of frames read from a video file."""
