"""A drive: one or more inputs read as one recording, with topic, time and stride selection."""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import TracebackType

from ingest.accounting import account_frames
from ingest.config import IngestConfig
from ingest.detect import detect_kind
from ingest.errors import IngestError
from ingest.file_sources import ImageFilesSource, VideoSource, image_files
from ingest.frame import Frame, WorkUnit
from ingest.naming import SYNTHETIC_CALLERID
from ingest.prefetch import Prefetched, prefetch_batches
from ingest.reading import read_frames
from ingest.selection import count_selected, split, window
from ingest.side_topics import CalibrationTimeline, GpsFix, SideCounts, read_calibrations, read_gps
from ingest.source import Source


def open_source(path: Path, config: IngestConfig) -> Source:
    """The source for one input path, of the kind its content shows; raises ``IngestError``."""
    kind = detect_kind(path)
    name = str(path)
    if kind in ("ros1", "ros2", "mcap"):
        from ingest.bag_source import open_ros1, open_ros2  # the bag readers: for bags only (0.1 s)

        return open_ros1(name) if kind == "ros1" else open_ros2(name, kind)
    if kind == "folder":
        files = image_files(path)
        return ImageFilesSource(name, files, config.folder_fps, "folder", start_time_ns(files[:1], config))
    if kind == "image":
        return ImageFilesSource(name, [path], config.folder_fps, "image", start_time_ns([path], config))
    return VideoSource(name, start_time_ns([path], config))


def start_time_ns(first: Sequence[Path], config: IngestConfig) -> int:
    """When a folder's or a video's first frame was taken: ``config.start_time_s``, else the modification
    time of its first file (0 when there is none)."""
    if config.start_time_s is not None:
        return round(config.start_time_s * 1e9)
    try:
        return first[0].stat().st_mtime_ns if first else 0
    except OSError:
        return 0


class Drive:
    """The selected image topics of a drive's inputs, as frames, batches or units of work.

    Sources are the input paths as given (each file of a split bag is its own source). With
    ``order_by_time`` ROS inputs are ordered by their first message, then folders and videos in the
    order given. Frames of one source come in record-time order, all selected topics merged.
    """

    def __init__(self, sources: Sequence[Source], config: IngestConfig) -> None:
        self.config = config
        if config.order_by_time:
            order = sorted(
                range(len(sources)),
                key=lambda i: (
                    not sources[i].absolute_clock,
                    sources[i].start_ns if sources[i].absolute_clock else 0,
                    i,
                ),
            )
            sources = [sources[i] for i in order]
        self._sources = {s.path: s for s in sources}
        clocks = [s.start_ns for s in sources if s.absolute_clock]
        self.start_ns = min(clocks) if clocks else 0
        """Record time the drive's clock starts at (the earliest message of its ROS inputs)."""
        self._selected = self._select_topics(sources, config.topics)
        self._ranges: dict[str, dict[str, tuple[int, int]]] = {}

    @staticmethod
    def _select_topics(sources: Sequence[Source], wanted: tuple[str, ...] | None) -> dict[str, list[str]]:
        if wanted is None:
            return {s.path: list(s.topics) for s in sources}
        for topic in wanted:
            if any(topic in s.topics for s in sources):
                continue
            names = _names(sources)
            kinds = {s.other_topics[topic] for s in sources if topic in s.other_topics}
            image_topics = sorted({t for s in sources for t in s.topics})
            if kinds:
                raise IngestError(
                    f"Topic {topic} in {names} is not an image topic (it is {kinds.pop()}); "
                    f"image topics there: {', '.join(image_topics)}.",
                    names,
                )
            raise IngestError(
                f"Topic {topic} is not in {names}; image topics there: {', '.join(image_topics)}.", names
            )
        selected = {s.path: [t for t in s.topics if t in wanted] for s in sources}
        for source in sources:
            if not selected[source.path]:
                source.warnings.append(
                    f"{source.path} has none of the selected topics; nothing is read from it."
                )
        return selected

    # -- what is there -------------------------------------------------------------------------------

    @property
    def sources(self) -> tuple[str, ...]:
        """Source paths, in the order frames come out."""
        return tuple(self._sources)

    @property
    def topics(self) -> tuple[str, ...]:
        """Selected image topics over all sources, sorted."""
        return tuple(sorted({t for topics in self._selected.values() for t in topics}))

    def source_topics(self, source: str) -> tuple[str, ...]:
        """Selected image topics of one source."""
        return tuple(self._selected[self._source(source).path])

    def source_kind(self, source: str) -> str:
        """Kind of one source: one of ``ingest.detect.KINDS`` or ``ros1_recovered``."""
        return self._source(source).kind

    def source(self, path: str) -> Source:
        """One input of the drive, as opened (for ``ingest.info``: its topics and timelines)."""
        return self._source(path)

    def calibrations(self) -> tuple[dict[tuple[str, str], CalibrationTimeline], SideCounts]:
        """Each selected image topic's camera calibrations over time, by (source, topic), where its bag
        has a sound one, and the count of calibration messages read and left out (``ingest.side_topics``)."""
        found, counts = {}, SideCounts()
        for path in self.sources:
            for topic in self.source_topics(path):
                timeline, read = read_calibrations(self._source(path), topic)
                counts.merge(read)
                if timeline is not None:
                    found[(path, topic)] = timeline
        return found, counts

    def gps_fixes(self) -> tuple[list[GpsFix], SideCounts]:
        """Every usable GPS fix of the drive (``sensor_msgs/NavSatFix`` topics), in time order, and the
        count of fixes read and left out (``ingest.side_topics.fix_problem``)."""
        fixes, counts = [], SideCounts()
        for source in self._sources.values():
            found, read = read_gps(source)
            fixes.extend(found)
            counts.merge(read)
        return sorted(fixes, key=lambda f: f.time_ns), counts

    def count_topic(self, source: str, topic: str) -> int:
        """Frames of one selected topic of one source that the selection keeps."""
        lo, hi = self.ranges(source)[topic]
        return count_selected(lo, hi, self.config.every)

    def message_types(self, source: str) -> dict[str, str]:
        """Message type of each selected topic of one source."""
        src = self._source(source)
        return {t: src.topics[t].msgtype for t in self._selected[src.path]}

    @property
    def warnings(self) -> list[str]:
        """What the user should know: recovered bags, unreadable stretches, unused inputs."""
        return [w for s in self._sources.values() for w in s.warnings]

    @property
    def synthetic(self) -> bool:
        """Whether every input was written by ``roadconf synth`` (``ingest.naming.SYNTHETIC_CALLERID``)."""
        return bool(self._sources) and all(SYNTHETIC_CALLERID in s.callerids for s in self._sources.values())

    @property
    def recovered(self) -> dict[str, int]:
        """Messages recovered from each unindexed (truncated) ROS1 bag, by source."""
        return {p: s.recovered for p, s in self._sources.items() if s.recovered is not None}

    def _source(self, path: str) -> Source:
        try:
            return self._sources[path]
        except KeyError:
            raise ValueError(
                f"{path!r} is not a source of this drive (sources: {list(self._sources)})"
            ) from None

    def ranges(self, source: str) -> dict[str, tuple[int, int]]:
        """Index range ``[lo, hi)`` in the time window, for each selected topic of a source."""
        src = self._source(source)
        if src.path not in self._ranges:
            base = self.start_ns if src.absolute_clock else src.start_ns
            start = None if self.config.start_ns is None else base + self.config.start_ns
            stop = None if self.config.end_ns is None else base + self.config.end_ns
            self._ranges[src.path] = {
                t: window(src.timeline(t), start, stop) for t in self._selected[src.path]
            }
        return self._ranges[src.path]

    def _unit_ranges(self, unit: WorkUnit) -> dict[str, tuple[int, int]]:
        src = self._source(unit.source)
        if unit.topic not in src.topics:
            raise ValueError(f"{unit.topic!r} is not an image topic of {unit.source}")
        if unit.topic in self._selected[src.path]:
            lo, hi = self.ranges(src.path)[unit.topic]
        else:
            lo, hi = 0, len(src.timeline(unit.topic))
        return {unit.topic: (max(lo, unit.start), min(hi, unit.stop))}

    def record_time_ns(self, source: str, topic: str, index: int) -> int:
        """Record time of message ``index`` of ``topic`` in ``source``, from the container's index."""
        return int(self._source(source).timeline(topic)[index])

    # -- what comes out ------------------------------------------------------------------------------

    def count(self, unit: WorkUnit | None = None) -> int:
        """Frames that ``frames(unit)`` yields, from the indexes (cheap; for a progress bar)."""
        every = self.config.every
        if unit is not None:
            return sum(count_selected(lo, hi, every) for lo, hi in self._unit_ranges(unit).values())
        return sum(count_selected(lo, hi, every) for s in self._sources for lo, hi in self.ranges(s).values())

    def units(self, max_frames: int | None = None) -> list[WorkUnit]:
        """The selection as (source, topic, index range) units of at most ``max_frames`` frames each.

        Units are independent: any process that opens the same inputs with the same config reads a
        unit's frames with ``frames(unit)``; together the units yield exactly ``frames()``. They come
        input by input and, within an input, by the record time of their first frame (ties by topic),
        so units done in order finish the drive's record order in order: its merge keeps up with them.
        """
        units = []
        for source in self._sources:
            mine = [
                WorkUnit(source, topic, a, b)
                for topic, (lo, hi) in self.ranges(source).items()
                for a, b in split(lo, hi, self.config.every, max_frames)
            ]
            mine.sort(key=lambda u: (self.record_time_ns(u.source, u.topic, u.start), u.topic))
            units.extend(mine)
        return units

    def frames(self, unit: WorkUnit | None = None) -> Iterator[Frame]:
        """Every selected frame (or those of one unit) in order, decoded or as an error record."""
        every, max_pixels = self.config.every, self.config.max_pixels
        if unit is not None:
            yield from read_frames(self._source(unit.source), self._unit_ranges(unit), every, max_pixels)
            return
        for path, source in self._sources.items():
            yield from read_frames(source, self.ranges(path), every, max_pixels)

    def accounted_frames(self, unit: WorkUnit) -> Iterator[Frame]:
        """``frames(unit)`` held to ingest's promise: every selected message of the unit exactly once, in
        index order (see ``ingest.accounting``); raises ``AccountingError`` on a reader bug."""
        record_time = lambda i: self.record_time_ns(unit.source, unit.topic, i)  # noqa: E731
        return account_frames(self.frames(unit), unit, self.config.every, record_time)

    def batches(self, unit: WorkUnit | None = None, batch_size: int = 4) -> Prefetched[Frame]:
        """``frames(unit)`` in lists of ``batch_size`` (a unit's accounted, see ``accounted_frames``),
        decoded ahead by a thread (bounded queue). The consumer picks the size: a network's batch."""
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if unit is None:
            make = self.frames
        else:
            self._unit_ranges(unit)  # fail here, not in the thread, on a unit of another drive
            make = lambda: self.accounted_frames(unit)  # noqa: E731
        return prefetch_batches(make, batch_size, self.config.prefetch_batches)

    def close(self) -> None:
        """Close every source."""
        for source in self._sources.values():
            source.close()

    def __enter__(self) -> Drive:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _names(sources: Sequence[Source]) -> str:
    """The inputs, for a message: all of them when few, else the first and last."""
    if len(sources) <= 3:
        return ", ".join(s.path for s in sources)
    return f"the {len(sources)} inputs {sources[0].path} ... {sources[-1].path}"


def _identity(path: Path) -> object:
    """What tells two inputs apart: the file itself (device and inode, so a symlink, a hard link or
    another spelling of a path is the same input), or the resolved path of one that does not exist."""
    try:
        st = os.stat(path)
    except OSError:
        return os.path.realpath(path)
    return (st.st_dev, st.st_ino)


def open_drive(paths: Sequence[str | Path] | str | Path, config: IngestConfig | None = None) -> Drive:
    """Open the inputs of one drive, checking each now; raises ``IngestError`` with one clear sentence."""
    if isinstance(paths, str | Path):
        paths = [paths]
    config = config or IngestConfig()
    if not paths:
        raise IngestError("No input given: pass at least one bag, MCAP file, image folder or video.")
    seen: dict[object, str] = {}
    sources: list[Source] = []
    try:
        for path in paths:
            name = str(path)
            key = _identity(Path(path))
            if key in seen:
                again = "" if seen[key] == name else f" (as {seen[key]}, by another path)"
                raise IngestError(f"{name} is given twice{again}; give each input once.", name)
            seen[key] = name
            sources.append(open_source(Path(path), config))
        return Drive(sources, config)
    except BaseException:
        for source in sources:
            source.close()
        raise
