"""Sample frames for the report, rebuilt from ``annotated.mcap`` alone: the input JPEG of ``T/image``, the
colour-mapped confidence of ``T/confidence`` blended over it, and the outlines of ``T/annotations``."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from mcap.exceptions import McapError
from mcap.reader import make_reader

from ingest.frame import FrameInfo
from reports.errors import OutputReadError
from reports.image_codec import decode_image, encode_jpeg
from reports.mcap_messages import (
    ANNOTATIONS_SUFFIX,
    CONFIDENCE_SUFFIX,
    IMAGE_SUFFIX,
    message_sequence,
    message_time_ns,
)


@dataclass(frozen=True, slots=True, eq=False)
class FrameMessages:
    """What the MCAP holds for one frame (None where a message is absent)."""

    image: np.ndarray | None
    confidence: np.ndarray | None
    annotations: ImageAnnotations | None


def read_frame_messages(mcap_path: Path, frames: Sequence[FrameInfo]) -> list[FrameMessages]:
    """For each frame, its image, confidence picture and annotations, matched by topic, time and
    sequence (``reports.mcap_messages``)."""
    found: list[dict[str, object]] = [{} for _ in frames]
    try:
        with open(mcap_path, "rb") as f:
            reader = make_reader(f)
            for n, frame in enumerate(frames):
                ns = message_time_ns(frame.stamp_ns, frame.log_time_ns)
                topics = [frame.topic + s for s in (IMAGE_SUFFIX, CONFIDENCE_SUFFIX, ANNOTATIONS_SUFFIX)]
                for _schema, channel, message in reader.iter_messages(
                    topics=topics, starting_at=ns, ending_at=ns
                ):
                    if message.sequence == message_sequence(frame.index):
                        found[n].setdefault(channel.topic[len(frame.topic) :], message.data)
    except (OSError, McapError, ValueError) as exc:
        raise OutputReadError(f"{mcap_path} is not a readable MCAP file: {exc}") from exc
    out = []
    for got in found:
        image = confidence = annotations = None
        if IMAGE_SUFFIX in got:
            image = decode_image(CompressedImage.FromString(got[IMAGE_SUFFIX]).data, "T/image JPEG")
        if CONFIDENCE_SUFFIX in got:
            confidence = decode_image(CompressedImage.FromString(got[CONFIDENCE_SUFFIX]).data, "T/confidence")
        if ANNOTATIONS_SUFFIX in got:
            annotations = ImageAnnotations.FromString(got[ANNOTATIONS_SUFFIX])
        out.append(FrameMessages(image=image, confidence=confidence, annotations=annotations))
    return out


def _bgr(color: object) -> tuple[int, int, int]:
    return (int(color.b * 255), int(color.g * 255), int(color.r * 255))  # type: ignore[attr-defined]


def render_overlay(messages: FrameMessages, alpha: float = 0.45) -> np.ndarray | None:
    """The input frame with the confidence map blended where it is above 0 and the outlines drawn.

    Few OpenCV and numpy calls a frame (each gives up the GIL, and waits to take it back while the
    report's plots are drawn beside it): the map's mask is made at its own size, and the outlines of
    one look are drawn in one call."""
    if messages.image is None:
        return None
    img = messages.image if messages.image.ndim == 3 else cv2.cvtColor(messages.image, cv2.COLOR_GRAY2BGR)
    h, w = img.shape[:2]
    if messages.confidence is not None:
        conf = messages.confidence
        if conf.ndim == 2:
            conf = cv2.cvtColor(conf, cv2.COLOR_GRAY2BGR)
        # the pixels the map leaves alone (colour-mapped confidence: 0 is black), at the map's size: the
        # nearest pixel's grey is the grey of the nearest pixel
        unmapped = (cv2.cvtColor(conf, cv2.COLOR_BGR2GRAY) == 0).view(np.uint8)
        unmapped = cv2.resize(unmapped, (w, h), interpolation=cv2.INTER_NEAREST)
        conf = cv2.resize(conf, (w, h), interpolation=cv2.INTER_NEAREST)
        out = cv2.addWeighted(img, 1.0 - alpha, conf, alpha, 0.0)
        cv2.copyTo(img, unmapped, out)
    else:
        out = img.copy()
    if messages.annotations is not None:
        _draw_outlines(out, [a for a in messages.annotations.points if len(a.points)])
    return out


def _draw_outlines(out: np.ndarray, annotations: list[PointsAnnotation]) -> None:
    """Each annotation's outline, in order; consecutive ones drawn alike go in one call."""
    if not annotations:
        return
    h, w = out.shape[:2]
    points = np.array([(p.x, p.y) for a in annotations for p in a.points], dtype=np.float64)
    ends = list(itertools.accumulate(len(a.points) for a in annotations))
    polys = np.split(np.rint(points).astype(np.int32).reshape(-1, 1, 2), ends[:-1])

    def look(drawn: tuple[PointsAnnotation, np.ndarray]) -> tuple[tuple[int, int, int], int, bool]:
        ann = drawn[0]
        # as thick as drawn for the MCAP, but never more than a 320th of the picture: on a thumbnail of a
        # small frame the outlines would cover it
        thickness = max(1, round(min(ann.thickness or 2, max(w, h) / 320)))
        return _bgr(ann.outline_color), thickness, ann.type == PointsAnnotation.LINE_LOOP

    for (color, thickness, closed), run in itertools.groupby(zip(annotations, polys, strict=True), key=look):
        cv2.polylines(out, [poly for _, poly in run], closed, color, thickness, cv2.LINE_AA)


def thumbnail_jpeg(image: np.ndarray, width: int, quality: int = 85) -> bytes:
    """``image`` scaled to ``width`` pixels wide, as JPEG."""
    h, w = image.shape[:2]
    if w > width:
        image = cv2.resize(image, (width, max(1, round(h * width / w))), interpolation=cv2.INTER_AREA)
    return encode_jpeg(image, quality)
