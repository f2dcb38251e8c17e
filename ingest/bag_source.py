"""ROS bags as sources: ROS1 ``.bag`` (indexed, or recovered when cut short), ROS2 bag folders
(sqlite3 or mcap storage) and plain ROS2 ``.mcap`` files, all read through ``rosbags``."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag1 import ReaderError as Reader1Error
from rosbags.rosbag2 import Reader as Reader2
from rosbags.rosbag2 import ReaderError as Reader2Error
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

from common import status
from ingest.bag_index import mcap_timelines, sqlite_timelines
from ingest.decode import decode_compressed, decode_raw, passthrough_jpeg
from ingest.errors import FrameError, IngestError
from ingest.ros1_recovery import RecoveredBag, RecoveryError
from ingest.side_topics import SIDE_TYPES
from ingest.source import Decoded, RawMessage, Source, TopicInfo
from ingest.typestore import build_typestore

RAW_IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
IMAGE_TYPES = (RAW_IMAGE, COMPRESSED_IMAGE)

_FATAL_ROS1 = ("version", "encryption", "Compression")
"""Words of rosbags' ROS1 errors that no recovery can help; any other open error means a bad index."""


def one_line(text: object, limit: int = 300) -> str:
    """An error text of a library as one line without its final full stop (YAML errors span lines)."""
    line = " ".join(str(text).split()).rstrip(".")
    return line if len(line) <= limit else line[: limit - 3] + "..."


def stamp_ns(msg: Any) -> int:
    """Header stamp of a message in nanoseconds."""
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def decode_message(msg: Any, msgtype: str, max_pixels: int) -> Decoded:
    """A deserialized image message as a ``Decoded``; a ``FrameError`` keeps what the header told."""
    stamp = stamp_ns(msg)
    frame_id = str(msg.header.frame_id)
    if msgtype == COMPRESSED_IMAGE:
        try:
            image = decode_compressed(msg.format, msg.data, max_pixels=max_pixels)
        except FrameError as err:
            err.stamp_ns, err.encoding = stamp, msg.format
            raise
        jpeg = passthrough_jpeg(msg.data)
        return Decoded(stamp, msg.format, image.shape[1], image.shape[0], image, jpeg, frame_id)
    try:
        image = decode_raw(
            msg.encoding, msg.width, msg.height, msg.step, msg.is_bigendian, msg.data, max_pixels=max_pixels
        )
    except FrameError as err:
        err.stamp_ns, err.encoding, err.width, err.height = stamp, msg.encoding, msg.width, msg.height
        raise
    return Decoded(stamp, msg.encoding, msg.width, msg.height, image, None, frame_id)


def _topic_summary(topics: dict[str, str], limit: int = 8) -> str:
    items = [f"{name} ({msgtype})" for name, msgtype in sorted(topics.items())]
    more = f" and {len(items) - limit} more" if len(items) > limit else ""
    return ", ".join(items[:limit]) + more if items else "none"


class BagSource(Source):
    """Common part of ROS bag sources: image topics, typestore, deserialization and decoding."""

    ros1: bool

    def _setup(
        self, path: str, connections: Sequence[tuple[str, str, MessageDefinitionFormat, str, int]]
    ) -> None:
        """Sort ``(topic, msgtype, definition format, definition, count)`` into image and other topics."""
        self.path = path
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        self.other_topics = {}
        self.other_counts = {}
        definitions = []
        for topic, msgtype, fmt, text, count in connections:
            if msgtype in IMAGE_TYPES:
                counts[topic] = counts.get(topic, 0) + count
                types[topic] = msgtype
                definitions.append((msgtype, fmt, text))
            else:
                self.other_topics[topic] = msgtype
                self.other_counts[topic] = self.other_counts.get(topic, 0) + count
                if msgtype in SIDE_TYPES:  # read too: calibrations and GPS fixes (``ingest.side_topics``)
                    definitions.append((msgtype, fmt, text))
        if not counts:
            raise IngestError(
                f"{path} has no image topic (sensor_msgs/Image or CompressedImage); "
                f"its topics: {_topic_summary(self.other_topics)}.",
                path,
            )
        self.topics = {topic: TopicInfo(types[topic], counts[topic]) for topic in sorted(counts)}
        self.typestore = build_typestore(definitions, ros1=self.ros1)
        self.absolute_clock = True

    def deserialize(self, data: Any, msgtype: str) -> Any:
        if self.ros1:
            return self.typestore.deserialize_ros1(data, msgtype)
        return self.typestore.deserialize_cdr(data, msgtype)

    def decode(self, raw: RawMessage, max_pixels: int) -> Decoded:
        try:
            msg = self.deserialize(raw.payload, raw.msgtype)
        except Exception as err:
            raise FrameError(
                status.BAD_MESSAGE,
                f"{len(raw.payload)} bytes do not deserialize as {raw.msgtype} ({one_line(err)})",
            ) from None
        return decode_message(msg, raw.msgtype, max_pixels)


def _storage_of(reader: Any, ros1: bool) -> tuple[str, str]:
    """A bag's storage id and serialization format (``Source.storage_id``, ``Source.serialization``)."""
    if ros1:
        return "rosbag v2.0", "ros1"
    storage = reader.storage
    kinds = {Sqlite3Reader: "sqlite3", McapReader: "mcap"}
    found = [kinds.get(type(item), type(item).__name__) for item in getattr(storage, "storages", [storage])]
    formats = {getattr(c.ext, "serialization_format", "") for c in reader.connections} - {""}
    return ", ".join(dict.fromkeys(found)), ", ".join(sorted(formats)) or "cdr"


class RosbagsSource(BagSource):
    """A bag read with a ``rosbags`` reader; one open reader is kept and lent, others opened on demand."""

    def __init__(self, path: str, opener: Callable[[], Any], reader: Any, ros1: bool, kind: str) -> None:
        super().__init__()
        self.kind = kind
        self.ros1 = ros1
        self._opener = opener
        self._idle: Any = reader
        self._readers = [reader]
        self._lock = threading.Lock()
        self._setup(
            path,
            [(c.topic, c.msgtype, c.msgdef.format, c.msgdef.data, c.msgcount) for c in reader.connections],
        )
        self.start_ns = reader.start_time if reader.message_count else 0
        self.storage_id, self.serialization = _storage_of(reader, ros1)
        self.callerids = frozenset(getattr(c.ext, "callerid", None) or "" for c in reader.connections) - {""}
        folder = Path(path)
        self.watch(sorted(f for f in folder.iterdir() if f.is_file()) if folder.is_dir() else [folder])

    @contextmanager
    def _borrow(self) -> Iterator[Any]:
        with self._lock:
            reader, self._idle = self._idle, None
        if reader is None:
            reader = self._opener()
            with self._lock:
                self._readers.append(reader)
        try:
            yield reader
        finally:
            with self._lock:
                if self._idle is None:
                    self._idle = reader
                else:
                    self._readers.remove(reader)
                    reader.close()

    def _connections(self, reader: Any, topics: Sequence[str]) -> list[Connection]:
        wanted = set(topics)
        return [c for c in reader.connections if c.topic in wanted and c.msgtype in IMAGE_TYPES]

    def read_side(self, topic: str) -> Iterator[tuple[int, Any]]:
        """(record time, message) of a non-image topic whose type the typestore knows; a message that
        does not deserialize comes as ``None`` (these are extras: a bad one is counted, and costs the
        outputs nothing else)."""
        if self.other_topics.get(topic) not in SIDE_TYPES:
            return
        with self._borrow() as reader:
            connections = [c for c in reader.connections if c.topic == topic]
            for conn, log_time, data in reader.messages(connections):
                try:
                    msg = self.deserialize(data, conn.msgtype)
                except Exception:
                    msg = None
                yield log_time, msg

    def read(self, topics: Sequence[str], start_ns: int, stop_ns: int) -> Iterator[RawMessage]:
        with self._borrow() as reader:
            connections = self._connections(reader, topics)
            if not connections:
                return
            for conn, log_time, data in reader.messages(connections, start=start_ns, stop=stop_ns):
                yield RawMessage(conn.topic, log_time, conn.msgtype, data)

    def _load_timelines(self, topics: Sequence[str]) -> dict[str, np.ndarray]:
        with self._borrow() as reader:
            found = self._index_timelines(reader, topics)
            if found is None:
                found = self._scan_timelines(reader, topics)
        return found

    def _index_timelines(self, reader: Any, topics: Sequence[str]) -> dict[str, np.ndarray] | None:
        if self.ros1:
            times: dict[str, list[int]] = {t: [] for t in topics}
            for conn in self._connections(reader, topics):
                times[conn.topic].extend(entry.time for entry in reader.indexes[conn.id])
            return {t: np.sort(np.asarray(v, dtype=np.int64)) for t, v in times.items()}
        storage = reader.storage
        storages = getattr(storage, "storages", [storage])
        parts: list[dict[str, np.ndarray]] = []
        for item in storages:
            if isinstance(item, Sqlite3Reader):
                found = sqlite_timelines(Path(item.path), topics)
            elif isinstance(item, McapReader):
                found = mcap_timelines(Path(item.path), topics)
            else:
                found = None
            if found is None:
                return None
            parts.append(found)
        return {t: np.sort(np.concatenate([p[t] for p in parts] or [np.zeros(0, np.int64)])) for t in topics}

    def _scan_timelines(self, reader: Any, topics: Sequence[str]) -> dict[str, np.ndarray]:
        """Record times by reading every message: the slow way, for storages without an index."""
        times: dict[str, list[int]] = {t: [] for t in topics}
        for conn, log_time, _ in reader.messages(self._connections(reader, topics)):
            times[conn.topic].append(log_time)
        return {t: np.sort(np.asarray(v, dtype=np.int64)) for t, v in times.items()}

    def close(self) -> None:
        with self._lock:
            readers, self._readers, self._idle = self._readers, [], None
        for reader in readers:
            reader.close()


class RecoveredRos1Source(BagSource):
    """A ROS1 bag without a usable index, read with the record scanner of ``ros1_recovery``."""

    ros1 = True

    def __init__(self, path: str, reason: str) -> None:
        super().__init__()
        self.kind = "ros1_recovered"
        self.watch([path])
        try:
            self.bag = RecoveredBag(Path(path))
        except (RecoveryError, OSError) as err:
            raise IngestError(f"{path} is not a readable ROS1 bag ({one_line(err)}).", path) from None
        scan = self.bag.scan
        if not scan.connections:
            raise IngestError(
                f"{path} has no usable index ({one_line(reason)}) and no complete connection record "
                f"to recover from its {scan.file_size} bytes.",
                path,
            )
        counts: dict[int, int] = {}
        for entry in scan.messages:
            counts[entry.conn] = counts.get(entry.conn, 0) + 1
        conns = scan.connections.values()
        self._setup(
            path,
            [(c.topic, c.msgtype, MessageDefinitionFormat.MSG, c.msgdef, counts.get(c.id, 0)) for c in conns],
        )
        self._conn_ids = {
            t: [c.id for c in conns if c.topic == t and c.msgtype in IMAGE_TYPES] for t in self.topics
        }
        self._conn_by_id = scan.connections
        self.start_ns = self.bag.start_ns
        self.recovered = len(scan.messages)
        images = sum(info.count for info in self.topics.values())
        where = (
            f"the end of the file cuts the record at byte {scan.cut_at} of {scan.file_size}"
            if scan.cut_at is not None
            else f"no record is cut ({scan.file_size} bytes)"
        )
        self.warnings.append(
            f"{path} has no usable index ({one_line(reason)}); recovered {self.recovered} complete "
            f"messages ({images} on image topics) by reading its records: {where}."
        )
        self.warnings.extend(f"{path}: {problem}." for problem in scan.problems)

    def _load_timelines(self, topics: Sequence[str]) -> dict[str, np.ndarray]:
        return {t: np.asarray(self.bag.times(self._conn_ids[t]), dtype=np.int64) for t in topics}

    def read(self, topics: Sequence[str], start_ns: int, stop_ns: int) -> Iterator[RawMessage]:
        ids = [i for t in topics for i in self._conn_ids.get(t, [])]
        for conn_id, log_time, data in self.bag.messages(ids, start_ns, stop_ns):
            conn = self._conn_by_id[conn_id]
            yield RawMessage(conn.topic, log_time, conn.msgtype, data)


def open_ros1(path: str) -> BagSource:
    """An indexed ROS1 bag through ``rosbags``, or, when its index is missing or damaged, recovered."""

    def opener() -> Reader1:
        reader = Reader1(Path(path))
        reader.open()
        return reader

    try:
        reader = opener()
    except PermissionError:
        raise IngestError(f"{path} cannot be read (permission denied).", path) from None
    except Reader1Error as err:
        message = str(err)
        if any(word in message for word in _FATAL_ROS1):
            raise IngestError(
                f"{path} is a ROS1 bag that cannot be read ({one_line(message)}).", path
            ) from None
        return RecoveredRos1Source(path, message)
    except Exception as err:  # rosbags asserts on some damaged indexes
        return RecoveredRos1Source(path, f"{type(err).__name__}: {err}")
    try:
        return RosbagsSource(path, opener, reader, ros1=True, kind="ros1")
    except BaseException:
        reader.close()
        raise


def open_ros2(path: str, kind: str) -> BagSource:
    """A ROS2 bag folder (``kind='ros2'``) or a plain ROS2 ``.mcap`` file (``kind='mcap'``)."""

    def opener() -> Reader2:
        reader = Reader2(Path(path))
        reader.open()
        return reader

    what = "ROS2 bag" if kind == "ros2" else "ROS2 MCAP file"
    try:
        reader = opener()
    except PermissionError:
        raise IngestError(f"{path} cannot be read (permission denied).", path) from None
    except (Reader2Error, FileNotFoundError, OSError) as err:
        raise IngestError(f"{path} is not a readable {what} ({one_line(err)}).", path) from None
    except Exception as err:
        raise IngestError(
            f"{path} is not a readable {what} ({type(err).__name__}: {one_line(err)}).", path
        ) from None
    try:
        return RosbagsSource(path, opener, reader, ros1=False, kind=kind)
    except BaseException:
        reader.close()
        raise
