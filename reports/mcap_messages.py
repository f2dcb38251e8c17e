# ruff: noqa: E501  (the docstring's table rows are long)
"""The four messages a frame becomes in ``annotated.mcap``, built as pure functions of a ``FrameRecord``.

For an input topic ``T``:

| topic | schema (encoding) | content |
|---|---|---|
| `T/image` | `foxglove.CompressedImage` (protobuf) | the input frame as JPEG |
| `T/confidence` | `foxglove.CompressedImage` (protobuf) | C_M colour-mapped (0 = black) as PNG, at the output resolution |
| `T/annotations` | `foxglove.ImageAnnotations` (protobuf) | each algorithm's regions (LINE_LOOP: ENet road outlines, lane polygons) and lines (LINE_STRIP), in its colour (the lane source's lanes one colour per lane, the ego lane filled stronger), a text with the counts, in `T/image` pixels |
| `T/disagreement` | `foxglove.CompressedImage` (protobuf) | where the algorithms disagree (``fusion.agreement``), colour-mapped (0 = black) as PNG, at the output resolution |
| `T/stats` | `roadconf.FrameStats` (jsonschema, json) | the row's numbers: ``STATS_JSON_SCHEMA`` |

Times: every message's log time, publish time and ``timestamp`` are the frame's header stamp; when the
stamp is 0 (a publisher that never set it) the bag's record time is used instead (``message_time_ns``).
The MCAP message ``sequence`` is the frame index (mod 2^32), which with the time identifies the frame.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.Point2_pb2 import Point2
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from foxglove_schemas_protobuf.TextAnnotation_pb2 import TextAnnotation
from google.protobuf.timestamp_pb2 import Timestamp

from fusion.registry import algorithm_info
from ingest.side_topics import Calibration, GpsFix
from reports.records import STAGES, FrameRecord
from reports.row import scalar_row

IMAGE_SUFFIX = "/image"
CONFIDENCE_SUFFIX = "/confidence"
ANNOTATIONS_SUFFIX = "/annotations"
#: The same annotations in the confidence map's pixels, to draw over ``T/confidence``.
CONFIDENCE_ANNOTATIONS_SUFFIX = "/confidence/annotations"
STATS_SUFFIX = "/stats"
DISAGREEMENT_SUFFIX = "/disagreement"
#: ``foxglove.CameraCalibration`` of each frame's camera, from the bag's ``camera_info`` (``job.side_messages``).
CALIBRATION_SUFFIX = "/calibration"
#: The temporal pass's topics (written once the drive's units have landed, see ``job.temporal_pass``).
TEMPORAL_SUFFIX = "/confidence_temporal"
TRACKS_SUFFIX = "/lane_tracks"
STATS_SCHEMA_NAME = "roadconf.FrameStats"

#: RGBA in [0, 1] of the overlays (each algorithm's own colour is its, ``fusion.registry.describe``).
REGION_FILL_ALPHA = 0.12
TEXT_COLOR = (1.0, 1.0, 1.0, 1.0)
TEXT_BACKGROUND = (0.0, 0.0, 0.0, 0.6)
#: One colour per lane of an algorithm drawn lane by lane (LaneNet's), left to right, cycling.
LANE_COLORS = (
    (1.0, 0.25, 0.25, 1.0),
    (1.0, 0.8, 0.1, 1.0),
    (0.2, 0.6, 1.0, 1.0),
    (0.9, 0.3, 1.0, 1.0),
    (0.1, 1.0, 1.0, 1.0),
    (1.0, 0.55, 0.0, 1.0),
)
LANE_FILL_ALPHA = 0.2


def message_time_ns(stamp_ns: int, log_time_ns: int) -> int:
    """The time a frame's messages carry: its header stamp, or the record time when the stamp is 0."""
    return int(stamp_ns) if stamp_ns > 0 else max(int(log_time_ns), 0)


def message_sequence(index: int) -> int:
    """The MCAP ``sequence`` of a frame's messages: its index within its topic, mod 2^32."""
    return int(index) & 0xFFFFFFFF


def frame_id_for(topic: str) -> str:
    """A ROS-style frame id from a topic, for a message without one of its own: no leading slash, only
    ``[A-Za-z0-9_./-]``."""
    return re.sub(r"[^A-Za-z0-9_./-]", "_", topic).strip("/") or "camera"


def timestamp(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _color(rgba: tuple[float, float, float, float], alpha: float | None = None) -> Color:
    r, g, b, a = rgba
    return Color(r=r, g=g, b=b, a=a if alpha is None else alpha)


def lane_color(i: int) -> tuple[float, float, float, float]:
    return LANE_COLORS[i % len(LANE_COLORS)]


def compressed_image(ns: int, frame_id: str, data: bytes, fmt: str) -> CompressedImage:
    """``foxglove.CompressedImage`` with the given bytes (``fmt`` is "jpeg" or "png")."""
    return CompressedImage(timestamp=timestamp(ns), frame_id=frame_id, data=data, format=fmt)


def _algorithm_text(rec: FrameRecord, name: str) -> str:
    info = algorithm_info(name)
    lines = f"{len(rec.lines.get(name, ()))} line(s), " if info.lanes else ""
    ego = f" (ego lane {rec.ego_lane})" if name == rec.lane_source and rec.ego_lane is not None else ""
    return f"{info.label} {lines}{rec.algorithm_regions[name]} {info.region_word}(s){ego}"


def counts_text(rec: FrameRecord) -> str:
    """The one-line summary drawn on the frame: each algorithm's counts, then the map's."""
    if not rec.ok:
        return f"frame {rec.index}: {rec.status}"
    mean = rec.confidence_mean
    conf = "no map" if not rec.has_map else f"mean C {mean:.2f}"
    flags = " · over lane limit" if rec.over_lane_limit else ""
    parts = [f"frame {rec.index}", *(_algorithm_text(rec, name) for name in rec.algorithms)]
    return f"{' · '.join(parts)} · {conf}{flags}"


def image_annotations(rec: FrameRecord, ns: int, size: tuple[int, int] | None = None) -> ImageAnnotations:
    """Outlines, point strips and the counts text, in the input image's pixel coordinates, or in those
    of an image of ``size`` (width, height) showing the same view (the confidence map's, so that they
    line up on ``T/confidence`` too)."""
    ts = timestamp(ns)
    width, height = (rec.width or 640), (rec.height or 480)
    sx, sy = (1.0, 1.0) if size is None else (size[0] / width, size[1] / height)
    thickness = max(1.0 if size else 2.0, sx * width / 400.0)
    msg = ImageAnnotations()

    def points(kind: int, pts: np.ndarray, outline: Color, fill: Color | None = None) -> None:
        ann = msg.points.add()
        ann.timestamp.CopyFrom(ts)
        ann.type = kind
        if size is not None:  # pixel centres aligned, as the map was resized
            pts = (np.asarray(pts, np.float64) + 0.5) * (sx, sy) - 0.5
        _add_points(ann.points, pts)
        ann.outline_color.CopyFrom(outline)
        if fill is not None:
            ann.fill_color.CopyFrom(fill)
        ann.thickness = thickness

    drawn = [algorithm_info(name) for name in rec.algorithms]
    for info in drawn:  # every algorithm's regions, then every algorithm's lines
        for i, outline in enumerate(rec.outlines.get(info.name, ())):
            if info.palette:
                c = lane_color(i)
                ego = info.name == rec.lane_source and i == rec.ego_lane  # the ego lane stands out
                alpha = min(1.0, 2 * LANE_FILL_ALPHA) if ego else LANE_FILL_ALPHA
                points(PointsAnnotation.LINE_LOOP, outline, _color(c), _color(c, alpha))
            else:
                points(
                    PointsAnnotation.LINE_LOOP,
                    outline,
                    _color(info.color),
                    _color(info.color, REGION_FILL_ALPHA),
                )
    for info in drawn:
        for i, line in enumerate(rec.lines.get(info.name, ())):
            points(PointsAnnotation.LINE_STRIP, line, _color(lane_color(i) if info.palette else info.color))
    font = max(8.0 if size else 14.0, sy * height / 30.0)
    msg.texts.append(
        TextAnnotation(
            timestamp=ts,
            position=Point2(x=8.0, y=8.0 + font),
            text=counts_text(rec),
            font_size=font,
            text_color=_color(TEXT_COLOR),
            background_color=_color(TEXT_BACKGROUND),
        )
    )
    return msg


def _add_points(points: Any, xy: np.ndarray) -> None:
    """(K, 2) pixel coordinates appended to a repeated ``Point2`` field (element by element: a third
    of the time of building each ``Point2`` first, for the same bytes)."""
    for x, y in np.asarray(xy, np.float64).tolist():
        point = points.add()
        point.x, point.y = x, y


def track_annotations(
    ns: int, width: int, strips: list[np.ndarray], track_ids: list[int]
) -> ImageAnnotations:
    """``T/lane_tracks``: each lane line (a (K, 2) strip in input pixels) coloured by its track id, the
    id written at the line's lowest point."""
    ts = timestamp(ns)
    msg = ImageAnnotations()
    font = max(14.0, width / 60.0)
    for strip, track in zip(strips, track_ids, strict=True):
        color = _color(lane_color(track))
        ann = msg.points.add()
        ann.timestamp.CopyFrom(ts)
        ann.type = PointsAnnotation.LINE_STRIP
        _add_points(ann.points, strip)
        ann.outline_color.CopyFrom(color)
        ann.thickness = max(3.0, width / 300.0)
        x, y = strip[-1]
        msg.texts.append(
            TextAnnotation(
                timestamp=ts,
                position=Point2(x=float(x), y=float(y) - 4.0),
                text=f"#{track}",
                font_size=font,
                text_color=color,
                background_color=_color(TEXT_BACKGROUND),
            )
        )
    return msg


def camera_calibration(ns: int, frame_id: str, calibration: Calibration) -> CameraCalibration:
    """``T/calibration``: the camera's intrinsics at a frame's time, in its image's ``frame_id``."""
    return CameraCalibration(
        timestamp=timestamp(ns),
        frame_id=frame_id,
        width=calibration.width,
        height=calibration.height,
        distortion_model=calibration.distortion_model,
        D=calibration.d,
        K=calibration.k,
        R=calibration.r,
        P=calibration.p,
    )


def location_fix(fix: GpsFix) -> LocationFix:
    """A GPS fix for Foxglove's Map panel (no covariance: NavSatFix's is often unset)."""
    return LocationFix(
        timestamp=timestamp(fix.time_ns),
        frame_id="gps",
        latitude=fix.latitude,
        longitude=fix.longitude,
        altitude=fix.altitude,
    )


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _sec_nsec(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def stats_json(rec: FrameRecord) -> bytes:
    """``T/stats`` payload: the Parquet row's numbers as strict JSON (non-finite numbers become null)."""
    row = scalar_row(rec)
    regions = None
    if row["region_source"] is not None:
        regions = [
            {"source": s, "area": a, "solidity": _finite(so), "weight": _finite(w)}
            for s, a, so, w in zip(
                row["region_source"],
                row["region_area"],
                row["region_solidity"],
                row["region_weight"],
                strict=True,
            )
        ]
    dropped = (
        "region_source",
        "region_area",
        "region_solidity",
        "region_weight",
        "source_bytes",
        "lane_track_ids",
        "lanes_held",
        "confidence_temporal_mean",
    )
    for name in dropped:  # the regions as a list below; a path's bytes stay the Parquet's, and the
        del row[name]  # temporal pass's results are T/lane_tracks and T/confidence_temporal
    for name in ("algorithm_regions", "agreement_iou"):  # the Parquet's maps, as JSON objects
        row[name] = None if row[name] is None else {k: _finite(v) for k, v in row[name]}
    out = {k: _finite(v) for k, v in row.items()}
    out["stamp"] = _sec_nsec(max(rec.stamp_ns, 0))
    out["log_time"] = _sec_nsec(max(rec.log_time_ns, 0))
    out["regions"] = regions
    return json.dumps(out, allow_nan=False, separators=(",", ":")).encode()


def _nullable(kind: str) -> dict[str, Any]:
    return {"type": [kind, "null"]}


_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
    "required": ["sec", "nsec"],
}

#: JSON schema of ``T/stats`` (results are null for a failed frame, timings null for a stage not run).
STATS_JSON_SCHEMA: dict[str, Any] = {
    "$schema": "http://json-schema.org/draft-07/schema#",
    "title": STATS_SCHEMA_NAME,
    "description": "Per-frame numbers of the road confidence pipeline (one row of frames.parquet).",
    "type": "object",
    "properties": {
        "source": {"type": "string"},
        "topic": {"type": "string"},
        "frame_index": {"type": "integer"},
        "stamp_ns": {"type": "integer"},
        "log_time_ns": {"type": "integer"},
        "stamp": _TIME,
        "log_time": _TIME,
        "width": {"type": "integer"},
        "height": {"type": "integer"},
        "encoding": {"type": "string"},
        "frame_id": {"type": "string"},
        "file": {"type": "string"},
        "status": {"type": "string"},
        "error": {"type": "string"},
        "enet_regions": _nullable("integer"),
        "lanenet_lines": _nullable("integer"),
        "lanenet_lanes": _nullable("integer"),
        "regions": {
            "type": ["array", "null"],
            "items": {
                "type": "object",
                "properties": {
                    "source": {"type": "string", "description": "the algorithm's name (of the run's)"},
                    "area": {"type": "integer"},
                    "solidity": _nullable("number"),
                    "weight": _nullable("number"),
                },
            },
        },
        "algorithm_regions": {"type": ["object", "null"], "additionalProperties": {"type": "integer"}},
        "agreement_iou": {"type": ["object", "null"], "additionalProperties": _nullable("number")},
        "agreement_min": _nullable("number"),
        "disagreement_mean": _nullable("number"),
        "confidence_mean": _nullable("number"),
        "confidence_nonzero": _nullable("number"),
        "has_map": _nullable("boolean"),
        "over_lane_limit": _nullable("boolean"),
        "ego_lane": _nullable("integer"),
        "line_fit": {"type": ["array", "null"], "items": {"type": "array", "items": {"type": "number"}}},
        "line_rows": {"type": ["array", "null"], "items": {"type": "array", "items": {"type": "number"}}},
        "cluster_capped": _nullable("boolean"),
        "warm_up": {"type": "boolean"},
        **{f"t_{stage}_ms": _nullable("number") for stage in STAGES},
    },
    "required": ["source", "topic", "frame_index", "stamp", "status"],
}
