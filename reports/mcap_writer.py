"""Writes ``annotated.mcap`` for Foxglove: per input topic ``T``, ``T/image``, ``T/confidence``,
``T/annotations`` and ``T/stats`` (see ``reports.mcap_messages`` for what each holds).

Chunked and compressed (lz4 by default, zstd on request), fully indexed, so Foxglove and both the Python
and TypeScript MCAP readers seek in it. Channels are created the first time a topic is seen. As with the
Parquet, the file is written under a ``.partial`` name, flushed to the disk and renamed on ``close()``.
``write_message`` adds one already-encoded message (the merge of a job's parts copies them so).

Which messages a record yields is ``reports.encoding.frame_messages``'s to say.
"""

from __future__ import annotations

import contextlib
import json
from collections import Counter
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import IO, Any

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from mcap import writer as mcap_writer_module
from mcap.writer import CompressionType, Writer

from reports.config import ReportsConfig
from reports.encoding import ANNOTATIONS, CALIBRATION, IMAGE, LOCATION, STATS, Message, frame_messages
from reports.errors import ReportsError
from reports.mcap_messages import STATS_JSON_SCHEMA, STATS_SCHEMA_NAME
from reports.partial_file import PartialFile
from reports.protobuf_schemas import file_descriptor_set
from reports.records import FrameRecord

LIBRARY = f"atlascar-roadconf (reports.mcap_writer), {mcap_writer_module.LIBRARY_IDENTIFIER}"
#: The header's profile: this program's files (Foxglove's protobuf and JSON-schema messages, no ROS
#: message definitions, so neither the "ros1" nor the "ros2" profile).
PROFILE = "roadconf"
_COMPRESSION = {"lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD, "none": CompressionType.NONE}

#: The kind of message each schema of the file carries (how ``write_message`` is told which it adds).
SCHEMA_KINDS: dict[str, str] = {
    CompressedImage.DESCRIPTOR.full_name: IMAGE,
    ImageAnnotations.DESCRIPTOR.full_name: ANNOTATIONS,
    STATS_SCHEMA_NAME: STATS,
    CameraCalibration.DESCRIPTOR.full_name: CALIBRATION,
    LocationFix.DESCRIPTOR.full_name: LOCATION,
}
#: Protobuf schemas registered the first time a message of theirs is written (most files have none).
_LAZY = {CALIBRATION: CameraCalibration, LOCATION: LocationFix}


class McapAnnotatedWriter(PartialFile):
    """``with McapAnnotatedWriter(out / "annotated.mcap") as w: w.write(record)``."""

    def __init__(self, path: Path | str, config: ReportsConfig | None = None) -> None:
        self.config = config or ReportsConfig()
        #: Messages written per output topic.
        self.message_counts: Counter[str] = Counter()
        try:
            self._begin(path)
            self._stream: IO[bytes] | None = open(self.partial_path, "wb")  # noqa: SIM115 (closed in _finish)
        except OSError as exc:
            raise ReportsError(f"cannot write {self.partial_path}: {exc.strerror or exc}") from exc
        self._writer = Writer(
            self._stream,
            chunk_size=self.config.mcap_chunk_bytes,
            compression=_COMPRESSION[self.config.mcap_compression],
        )
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._image_schema = self._writer.register_schema(
            name=CompressedImage.DESCRIPTOR.full_name,
            encoding="protobuf",
            data=file_descriptor_set(CompressedImage),
        )
        self._annotations_schema = self._writer.register_schema(
            name=ImageAnnotations.DESCRIPTOR.full_name,
            encoding="protobuf",
            data=file_descriptor_set(ImageAnnotations),
        )
        self._stats_schema = self._writer.register_schema(
            name=STATS_SCHEMA_NAME, encoding="jsonschema", data=json.dumps(STATS_JSON_SCHEMA).encode()
        )
        self._kinds = {
            IMAGE: (self._image_schema, "protobuf"),
            ANNOTATIONS: (self._annotations_schema, "protobuf"),
            STATS: (self._stats_schema, "json"),
        }
        self._channels: dict[str, int] = {}
        #: Smallest and largest log time written so far (None before the first message).
        self.time_range: tuple[int, int] | None = None

    def _channel(self, topic: str, schema_id: int, encoding: str) -> int:
        channel = self._channels.get(topic)
        if channel is None:
            channel = self._writer.register_channel(
                topic=topic, message_encoding=encoding, schema_id=schema_id
            )
            self._channels[topic] = channel
        return channel

    @property
    def messages_written(self) -> int:
        return sum(self.message_counts.values())

    def write_message(
        self, topic: str, kind: str, log_time: int, publish_time: int, sequence: int, data: bytes
    ) -> None:
        """Add one encoded message of ``kind`` (``"image"``, ``"annotations"`` or ``"stats"``)."""
        if self._stream is None:
            raise ReportsError(f"{self.path} is already closed")
        if kind not in self._kinds and kind in _LAZY:
            message_class = _LAZY[kind]
            descriptors = file_descriptor_set(message_class)
            name = message_class.DESCRIPTOR.full_name
            schema = self._writer.register_schema(name=name, encoding="protobuf", data=descriptors)
            self._kinds[kind] = (schema, "protobuf")
        schema_id, encoding = self._kinds[kind]
        channel = self._channel(topic, schema_id, encoding)
        try:
            self._writer.add_message(
                channel_id=channel, log_time=log_time, publish_time=publish_time, sequence=sequence, data=data
            )
        except OSError as exc:
            raise ReportsError(f"cannot write {self.partial_path}: {exc.strerror or exc}") from exc
        self.message_counts[topic] += 1
        lo, hi = self.time_range or (log_time, log_time)
        self.time_range = (min(lo, log_time), max(hi, log_time))

    def add_json_kind(self, kind: str, name: str, schema: Mapping[str, Any]) -> None:
        """Messages of another JSON schema, written as ``kind`` from now on (a file other than the job's
        own, ``roadconf compare``'s, adds its per-frame figures so)."""
        if kind not in self._kinds:
            schema_id = self._writer.register_schema(
                name=name, encoding="jsonschema", data=json.dumps(schema).encode()
            )
            self._kinds[kind] = (schema_id, "json")

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """A ``Metadata`` record (``mcap info`` and Foxglove show it): ``name`` and its string pairs."""
        if self._stream is None:
            raise ReportsError(f"{self.path} is already closed")
        try:
            self._writer.add_metadata(name, dict(data))
        except OSError as exc:
            raise ReportsError(f"cannot write {self.partial_path}: {exc.strerror or exc}") from exc

    def write(self, record: FrameRecord) -> None:
        """Add the frame's messages (``reports.encoding.frame_messages`` says which)."""
        self.write_messages(frame_messages(record, self.config))

    def write_messages(self, messages: Iterable[Message]) -> None:
        """Add already-encoded messages, in order."""
        for m in messages:
            self.write_message(m.topic, m.kind, m.log_time, m.publish_time, m.sequence, m.data)

    def _is_open(self) -> bool:
        return self._stream is not None

    def _finish(self) -> None:
        assert self._stream is not None
        stream, self._stream = self._stream, None
        try:
            self._writer.finish()
            stream.close()  # flushes: a full disk may show only here
        except OSError as exc:
            raise ReportsError(f"cannot write {self.partial_path}: {exc.strerror or exc}") from exc
        finally:
            if not stream.closed:
                with contextlib.suppress(OSError):  # already failing: the first error is reported
                    stream.close()
