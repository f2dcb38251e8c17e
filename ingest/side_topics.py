"""What a recording holds beside its images: each camera's calibration (``sensor_msgs/CameraInfo``) and
the drive's GPS fixes (``sensor_msgs/NavSatFix``), as plain values for the outputs.

A camera's calibration is the first message of the ``camera_info`` topic next to its image topic
(``/ns/image_raw`` and ``/ns/camera_info``, as ROS camera drivers name them). GPS fixes come from every
``NavSatFix`` topic of the drive. Sources that hold no such topic (folders, videos, a recovered bag)
give none.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Protocol

CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
NAV_SAT_FIX = "sensor_msgs/msg/NavSatFix"
SIDE_TYPES = (CAMERA_INFO, NAV_SAT_FIX)


class SideReader(Protocol):
    """A source that can stream a non-image topic's messages, deserialized."""

    other_topics: dict[str, str]

    def read_side(self, topic: str) -> Iterator[tuple[int, Any]]: ...


@dataclass(frozen=True, slots=True)
class Calibration:
    """A camera's intrinsics as ``sensor_msgs/CameraInfo`` gives them (row-major K 3×3, R 3×3, P 3×4)."""

    topic: str
    frame_id: str
    width: int
    height: int
    distortion_model: str
    d: tuple[float, ...]
    k: tuple[float, ...]
    r: tuple[float, ...]
    p: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class GpsFix:
    """One GPS fix: when it was recorded, where (degrees, metres) and from which topic."""

    topic: str
    time_ns: int
    latitude: float
    longitude: float
    altitude: float
    status: int


def calibration_topic(image_topic: str) -> str:
    """``/x/image_raw`` -> ``/x/camera_info``."""
    return image_topic.rsplit("/", 1)[0] + "/camera_info"


def _field(msg: Any, name: str) -> Any:
    """A CameraInfo field by its ROS2 (lower case) or ROS1 (upper case) name."""
    return getattr(msg, name) if hasattr(msg, name) else getattr(msg, name.upper())


def read_calibration(source: SideReader, image_topic: str) -> Calibration | None:
    """The first calibration of the camera of ``image_topic`` in ``source``, or None."""
    topic = calibration_topic(image_topic)
    if source.other_topics.get(topic) != CAMERA_INFO:
        return None
    for _, msg in source.read_side(topic):
        return Calibration(
            topic=topic,
            frame_id=str(msg.header.frame_id),
            width=int(msg.width),
            height=int(msg.height),
            distortion_model=str(msg.distortion_model),
            **{name: tuple(float(v) for v in _field(msg, name)) for name in ("d", "k", "r", "p")},
        )
    return None


def read_gps(source: SideReader) -> list[GpsFix]:
    """Every GPS fix of ``source``, in record order per topic."""
    fixes = []
    for topic, msgtype in sorted(source.other_topics.items()):
        if msgtype != NAV_SAT_FIX:
            continue
        for time_ns, msg in source.read_side(topic):
            fixes.append(GpsFix(topic, int(time_ns), float(msg.latitude), float(msg.longitude),
                                float(msg.altitude), int(msg.status.status)))  # fmt: skip
    return fixes
