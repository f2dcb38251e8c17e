"""Image folders, single image files and video files as sources, so frames exported from other tools
go through the same path as bags. Their clock is relative: a folder's frame ``i`` is at
``i / folder_fps`` seconds, a video's at ``i / its fps``."""

from __future__ import annotations

import os
import re
from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np

from common import status
from ingest.config import FOLDER_TOPIC, VIDEO_TOPIC
from ingest.decode import passthrough_jpeg, read_image_file, to_bgr8
from ingest.errors import FrameError, IngestError
from ingest.source import Decoded, RawMessage, Source, TopicInfo, file_state, what_changed

IMAGE_SUFFIXES = frozenset(
    {".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm", ".pnm"}
)
VIDEO_SUFFIXES = frozenset({".mp4", ".avi", ".mkv", ".mov", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv", ".flv"})

_DIGITS = re.compile(r"(\d+)")


def natural_key(name: str) -> tuple:
    """Sort key that orders ``2.jpg`` before ``10.jpg`` (TuSimple clips are named 1.jpg ... 20.jpg)."""
    return tuple(int(part) if part.isdigit() else part.lower() for part in _DIGITS.split(name))


def image_files(folder: Path) -> list[Path]:
    """Image files directly in ``folder``, in natural name order: every entry named as an image that is
    not a folder, a symbolic link that leads nowhere (dangling, a loop) included, which becomes a
    ``read_error`` row rather than being left out unsaid."""
    files = [p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and not p.is_dir()]
    return sorted(files, key=lambda p: natural_key(p.name))


def left_out_files(folder: Path) -> list[str]:
    """The names of the files in an image folder that are not images by their names (a labels file,
    notes): left out of the drive, and said so (``ImageFilesSource.warnings``)."""
    names = [p.name for p in folder.iterdir() if not p.is_dir() and not p.name.startswith(".")]
    return sorted((n for n in names if Path(n).suffix.lower() not in IMAGE_SUFFIXES), key=natural_key)


class ImageFilesSource(Source):
    """A folder of images (sorted by name) or one image file, on the pseudo-topic ``/images``."""

    absolute_clock = False

    def __init__(self, path: str, files: Sequence[Path], fps: float, kind: str, start_ns: int = 0) -> None:
        super().__init__()
        self.path, self.kind, self.files = path, kind, list(files)
        self.start_ns = start_ns  # the first frame's time; the others follow at the folder's rate
        self.topics = {FOLDER_TOPIC: TopicInfo("image_file", len(self.files))}
        self.other_topics = {}
        self._period_ns = 1e9 / fps
        self._states = [file_state(f) for f in self.files]  # an image file read later must be this one
        others = left_out_files(Path(path)) if kind == "folder" else []
        if others:
            shown = ", ".join(others[:3]) + (" …" if len(others) > 3 else "")
            self.warnings.append(
                f"{len(others)} file(s) of {path} are not images by their names and are left out: {shown}"
            )

    def changed(self, raw: RawMessage | None = None) -> str | None:
        if self.kind == "folder" and not os.path.isdir(self.path):
            return f"the folder {self.path} is gone"
        if raw is None:
            return None
        return what_changed(self.files[raw.payload], self._states[raw.payload], growing_ok=False)

    def file_of(self, raw: RawMessage) -> str:
        return str(self.files[raw.payload])

    def _load_timelines(self, topics: Sequence[str]) -> dict[str, np.ndarray]:
        times = self.start_ns + np.round(np.arange(len(self.files)) * self._period_ns).astype(np.int64)
        return {t: times for t in topics}

    def read(self, topics: Sequence[str], start_ns: int, stop_ns: int) -> Iterator[RawMessage]:
        if FOLDER_TOPIC not in topics:
            return
        times = self.timeline(FOLDER_TOPIC)
        lo, hi = np.searchsorted(times, [start_ns, stop_ns], side="left")
        for i in range(int(lo), int(hi)):
            yield RawMessage(FOLDER_TOPIC, int(times[i]), "image_file", i)

    def decode(self, raw: RawMessage, max_pixels: int) -> Decoded:
        file = self.files[raw.payload]
        try:
            image, encoding, data = read_image_file(file, max_pixels=max_pixels)
        except FrameError as err:
            stamp = 0 if err.status == status.READ_ERROR else raw.log_time_ns
            size = {"width": err.width, "height": err.height}
            raise FrameError(err.status, str(err), stamp_ns=stamp, **size) from None
        if encoding == "image":
            encoding = file.suffix.lstrip(".").lower()
        height, width = image.shape[:2]
        return Decoded(raw.log_time_ns, encoding, width, height, image, passthrough_jpeg(data))


def _fourcc(cap: cv2.VideoCapture) -> str:
    code = int(cap.get(cv2.CAP_PROP_FOURCC))
    text = "".join(chr((code >> (8 * i)) & 0xFF) for i in range(4)).strip("\0 ")
    return text if text.isprintable() and text else "video"


class VideoSource(Source):
    """A video file through OpenCV's FFmpeg backend, on the pseudo-topic ``/video``.

    The frame count comes from the container; frames it announces but that do not decode come out
    as ``read_error`` records, so the count stays true.
    """

    absolute_clock = False
    kind = "video"

    def __init__(self, path: str, start_ns: int = 0) -> None:
        super().__init__()
        self.path = path
        self.start_ns = start_ns  # the first frame's time; the others follow at the video's rate
        self.watch([path])
        self._fd: int | None = None
        self._opened_as = path
        if not _is_utf8(path):  # OpenCV crashes on such a name: it opens the file we hold open instead
            try:
                self._fd = os.open(path, os.O_RDONLY)
            except OSError as err:
                raise IngestError(f"{path} cannot be read ({err.strerror}).", path) from None
            self._opened_as = f"/proc/self/fd/{self._fd}"
        try:
            count, fps = self._count()
        except BaseException:
            self.close()
            raise
        self.fps = fps if fps and np.isfinite(fps) and fps > 0 else 30.0
        self.topics = {VIDEO_TOPIC: TopicInfo("video_frame", count)}
        self.other_topics = {}

    def _count(self) -> tuple[int, float]:
        """The frames the video has and its frame rate; sets its encoding."""
        cap = self._open()
        try:
            fps = cap.get(cv2.CAP_PROP_FPS)
            count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            self.encoding = _fourcc(cap)
            if count <= 0:  # some containers do not say: count by demuxing once
                count = 0
                while cap.grab():
                    count += 1
        finally:
            cap.release()
        if count == 0:
            raise IngestError(f"{self.path} is a video without frames.", self.path)
        return count, fps

    def _open(self) -> cv2.VideoCapture:
        cap = cv2.VideoCapture(self._opened_as, cv2.CAP_FFMPEG)
        if not cap.isOpened():
            cap.release()
            raise IngestError(f"{self.path} cannot be opened as a video.", self.path)
        return cap

    def _load_timelines(self, topics: Sequence[str]) -> dict[str, np.ndarray]:
        count = self.topics[VIDEO_TOPIC].count
        times = self.start_ns + np.round(np.arange(count) * (1e9 / self.fps)).astype(np.int64)
        return {t: times for t in topics}

    def read(self, topics: Sequence[str], start_ns: int, stop_ns: int) -> Iterator[RawMessage]:
        if VIDEO_TOPIC not in topics:
            return
        times = self.timeline(VIDEO_TOPIC)
        lo, hi = (int(v) for v in np.searchsorted(times, [start_ns, stop_ns], side="left"))
        cap = self._open()
        try:
            for _ in range(lo):  # grab, not seek: seeking lands on key frames in many codecs
                if not cap.grab():
                    return
            for i in range(lo, hi):
                if not cap.grab():
                    self.warnings.append(f"{self.path}: the video ends after {i} of {len(times)} frames.")
                    return
                yield RawMessage(VIDEO_TOPIC, int(times[i]), "video_frame", cap)
        finally:
            cap.release()

    def decode(self, raw: RawMessage, max_pixels: int) -> Decoded:
        ok, frame = raw.payload.retrieve()
        if not ok or frame is None:
            raise FrameError(
                status.DECODE_ERROR, "the video frame could not be decoded", stamp_ns=raw.log_time_ns
            )
        height, width = frame.shape[:2]
        if width * height > max_pixels:
            raise FrameError(
                status.BAD_SIZE,
                f"image of {width}x{height} is over the limit of {max_pixels} pixels",
                stamp_ns=raw.log_time_ns,
            )
        return Decoded(raw.log_time_ns, self.encoding, width, height, to_bgr8(frame))

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def _is_utf8(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True
