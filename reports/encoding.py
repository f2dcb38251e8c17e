"""A frame's outputs encoded, ready to append: its Parquet row (PNG masks included) and its MCAP messages.

``encode_frame`` is a pure function of a ``FrameRecord``: the costly part of writing (PNG and JPEG
encoding, protobuf and JSON serialisation) done wherever the caller likes (a writer thread, a worker
process), so that the writers themselves only append bytes. A frame that arrived as JPEG goes to
``T/image`` as it came (``FrameRecord.jpeg``), not decoded and re-encoded.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from reports.config import ReportsConfig
from reports.image_codec import colormapped_png, confidence_to_u8, encode_jpeg, encode_png
from reports.mcap_messages import (
    ANNOTATIONS_SUFFIX,
    CONFIDENCE_ANNOTATIONS_SUFFIX,
    CONFIDENCE_SUFFIX,
    DISAGREEMENT_SUFFIX,
    IMAGE_SUFFIX,
    STATS_SUFFIX,
    compressed_image,
    frame_id_for,
    image_annotations,
    message_sequence,
    message_time_ns,
    stats_json,
)
from reports.records import FrameRecord
from reports.row import png_row, scalar_row

IMAGE, ANNOTATIONS, STATS = "image", "annotations", "stats"
#: What a drive's other topics give (``job.side_messages``): a camera's calibration, a GPS fix.
CALIBRATION, LOCATION = "calibration", "location"


@dataclass(frozen=True, slots=True)
class Message:
    """One MCAP message: its topic, the kind of its schema, times, sequence and serialised payload."""

    topic: str
    kind: str  # IMAGE, ANNOTATIONS or STATS
    log_time: int
    publish_time: int
    sequence: int
    data: bytes


@dataclass(frozen=True, slots=True)
class EncodedFrame:
    """A frame as the writers take it: its row (every column of ``FRAMES_SCHEMA``) and its messages."""

    row: dict[str, Any]
    messages: tuple[Message, ...]

    @property
    def status(self) -> str:
        return self.row["status"]

    @property
    def cluster_capped(self) -> bool:
        return bool(self.row["status"] == "ok" and self.row["cluster_capped"])


def frame_messages(
    record: FrameRecord, config: ReportsConfig, confidence_png: bytes | None = None
) -> tuple[Message, ...]:
    """``T/stats`` always (a failed frame too, with its error); ``T/image`` and ``T/annotations`` when
    the record has a picture (its JPEG or its pixels); ``T/confidence`` when it has a confidence map
    (``confidence_png``: the row's grey PNG of it, if encoded already); ``T/disagreement`` when it has
    its algorithms' disagreement."""
    ns = message_time_ns(record.stamp_ns, record.log_time_ns)
    seq = message_sequence(record.index)
    frame_id = record.frame_id or frame_id_for(record.topic)
    topic = record.topic
    out = []
    if record.jpeg is not None or record.image is not None:
        jpeg = record.jpeg if record.jpeg is not None else encode_jpeg(record.image, config.jpeg_quality)
        data = compressed_image(ns, frame_id, jpeg, "jpeg").SerializeToString()
        out.append(Message(topic + IMAGE_SUFFIX, IMAGE, ns, ns, seq, data))
    if record.confidence is not None:
        grey = confidence_png or encode_png(confidence_to_u8(record.confidence), config.png_compression)
        png = colormapped_png(grey, config.confidence_colormap)
        data = compressed_image(ns, frame_id, png, "png").SerializeToString()
        out.append(Message(topic + CONFIDENCE_SUFFIX, IMAGE, ns, ns, seq, data))
    if record.jpeg is not None or record.image is not None:
        data = image_annotations(record, ns).SerializeToString()
        out.append(Message(topic + ANNOTATIONS_SUFFIX, ANNOTATIONS, ns, ns, seq, data))
    if record.confidence is not None:
        map_size = (record.confidence.shape[1], record.confidence.shape[0])
        data = image_annotations(record, ns, map_size).SerializeToString()
        out.append(Message(topic + CONFIDENCE_ANNOTATIONS_SUFFIX, ANNOTATIONS, ns, ns, seq, data))
    out.append(Message(topic + STATS_SUFFIX, STATS, ns, ns, seq, stats_json(record)))
    if record.disagreement is not None:
        grey = encode_png(confidence_to_u8(record.disagreement), config.png_compression)
        png = colormapped_png(grey, config.disagreement_colormap)
        data = compressed_image(ns, frame_id, png, "png").SerializeToString()
        out.append(Message(topic + DISAGREEMENT_SUFFIX, IMAGE, ns, ns, seq, data))
    return tuple(out)


def frame_row(record: FrameRecord, config: ReportsConfig) -> dict[str, Any]:
    """Every column of the record's ``frames.parquet`` row."""
    return {**scalar_row(record), **png_row(record, config.png_compression)}


def encode_frame(record: FrameRecord, config: ReportsConfig) -> EncodedFrame:
    """The record's row and messages (see the module docstring)."""
    row = frame_row(record, config)
    return EncodedFrame(row, frame_messages(record, config, row["confidence_png"]))
