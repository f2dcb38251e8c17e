"""What a recording holds beside its images: each camera's calibration (``sensor_msgs/CameraInfo``) and
the drive's GPS fixes (``sensor_msgs/NavSatFix``), as plain values for the outputs, checked.

A camera's calibration comes from the ``camera_info`` topic next to its image topic (``/ns/image_raw``
and ``/ns/camera_info``, as ROS camera drivers name them; ``/ns/image_raw/compressed``, image_transport's,
has ``/ns/camera_info`` too). Every message of it is read, and each frame
gets the calibration in force at its record time (``CalibrationTimeline.at``): a camera recalibrated
mid-drive is described as it was. GPS fixes come from every ``NavSatFix`` topic of the drive.

Both are checked (``calibration_problem``, ``fix_problem``): a calibration with an absurd size,
non-finite intrinsics or a distortion vector longer than any model has, and a fix that is not finite,
lies outside the globe, or says the receiver had no fix (receivers without one publish NaN or zeros),
are left out and counted by reason (``SideCounts``, for run.json): data to record, never a crash.
Sources that hold no such topic (folders, videos, a recovered bag) give none.
"""

from __future__ import annotations

import bisect
import math
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
NAV_SAT_FIX = "sensor_msgs/msg/NavSatFix"
SIDE_TYPES = (CAMERA_INFO, NAV_SAT_FIX)
#: The largest image a calibration may describe: the largest image ingest decodes (8K UHD).
MAX_CALIBRATION_PIXELS = 7680 * 4320
#: Distortion coefficients of the longest model there is (OpenCV's rational + thin prism + tilted: 14).
MAX_DISTORTION = 14
#: ``sensor_msgs/NavSatStatus.STATUS_NO_FIX``: the receiver could not fix its position.
STATUS_NO_FIX = -1
#: Why a message could not be read at all (``read_side`` gives ``None`` for it).
UNREADABLE = "the message does not deserialize"


class SideReader(Protocol):
    """A source that can stream a non-image topic's messages, deserialized (``None`` for one that does
    not deserialize)."""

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


@dataclass
class SideCounts:
    """Messages of a side topic read, and those left out by reason (for run.json)."""

    read: int = 0
    left_out: Counter[str] = field(default_factory=Counter)

    def add(self, problem: str | None) -> None:
        self.read += 1
        if problem is not None:
            self.left_out[problem] += 1

    def merge(self, other: SideCounts) -> None:
        self.read += other.read
        self.left_out.update(other.left_out)

    def as_json(self) -> dict[str, Any]:
        return {
            "read": self.read,
            "used": self.read - sum(self.left_out.values()),
            "left_out": dict(sorted(self.left_out.items())),
        }


@dataclass(frozen=True, slots=True)
class CalibrationTimeline:
    """A camera's calibrations over the drive: each one from the record time it was first seen (a
    calibration repeated message after message is kept once)."""

    times_ns: tuple[int, ...]
    calibrations: tuple[Calibration, ...]

    def at(self, time_ns: int) -> Calibration:
        """The calibration in force at ``time_ns``: the last one recorded by then (the first one for a
        frame recorded before any)."""
        i = bisect.bisect_right(self.times_ns, time_ns) - 1
        return self.calibrations[max(i, 0)]


#: image_transport's transports: a transported topic is its base topic plus one of these
#: (``/x/image_raw/compressed`` is ``/x/image_raw`` as JPEG or PNG).
TRANSPORTS = ("compressed", "compressedDepth", "theora", "ffmpeg", "h264", "zstd")


def calibration_topic(image_topic: str) -> str:
    """The ``camera_info`` beside an image topic, as ROS camera drivers and image_transport name it:
    ``/x/image_raw`` and ``/x/image_raw/compressed`` -> ``/x/camera_info``."""
    base, _, last = image_topic.rstrip("/").rpartition("/")
    if last in TRANSPORTS and base:
        image_topic = base
    return image_topic.rsplit("/", 1)[0] + "/camera_info"


def _field(msg: Any, name: str) -> Any:
    """A CameraInfo field by its ROS2 (lower case) or ROS1 (upper case) name."""
    return getattr(msg, name) if hasattr(msg, name) else getattr(msg, name.upper())


def calibration_problem(
    width: int, height: int, d: Sequence[float], k: Sequence[float], r: Sequence[float], p: Sequence[float]
) -> str | None:
    """Why a camera_info's values cannot describe a camera, as words for run.json; ``None`` when sound."""
    if width < 1 or height < 1 or width * height > MAX_CALIBRATION_PIXELS:
        return "its image size is 0 or larger than 8K UHD"
    if len(d) > MAX_DISTORTION:
        return f"it has more than {MAX_DISTORTION} distortion coefficients"
    if (len(k), len(r), len(p)) != (9, 9, 12):
        return "its K, R or P matrix has the wrong number of values"
    if not all(math.isfinite(v) for values in (d, k, r, p) for v in values):
        return "its D, K, R or P holds a value that is not finite"
    return None


def _calibration(topic: str, msg: Any) -> tuple[Calibration | None, str | None]:
    """The message as a ``Calibration``, or why not."""
    if msg is None:
        return None, UNREADABLE
    width, height = int(msg.width), int(msg.height)
    d = _field(msg, "d")
    if len(d) > MAX_DISTORTION:  # before copying a hostile 100,000 of them
        return None, f"it has more than {MAX_DISTORTION} distortion coefficients"
    values = {name: tuple(float(v) for v in _field(msg, name)) for name in ("d", "k", "r", "p")}
    problem = calibration_problem(width, height, **values)
    if problem is not None:
        return None, problem
    return Calibration(
        topic=topic,
        frame_id=str(msg.header.frame_id),
        width=width,
        height=height,
        distortion_model=str(msg.distortion_model),
        **values,
    ), None


def read_calibrations(source: SideReader, image_topic: str) -> tuple[CalibrationTimeline | None, SideCounts]:
    """The calibrations of the camera of ``image_topic`` in ``source`` (``None`` when it has no sound
    one), and the count of its messages read and left out."""
    topic = calibration_topic(image_topic)
    counts = SideCounts()
    if source.other_topics.get(topic) != CAMERA_INFO:
        return None, counts
    times: list[int] = []
    kept: list[Calibration] = []
    for time_ns, msg in source.read_side(topic):
        calibration, problem = _calibration(topic, msg)
        counts.add(problem)
        if calibration is None or (kept and kept[-1] == calibration):
            continue
        if times and time_ns < times[-1]:  # record times out of order: keep the timeline sorted
            i = bisect.bisect_right(times, time_ns)
            times.insert(i, int(time_ns))
            kept.insert(i, calibration)
            continue
        times.append(int(time_ns))
        kept.append(calibration)
    if not kept:
        return None, counts
    return CalibrationTimeline(tuple(times), tuple(kept)), counts


def fix_problem(fix: GpsFix) -> str | None:
    """Why a GPS fix cannot be placed on a map, as words for run.json; ``None`` when it can."""
    if fix.status == STATUS_NO_FIX:
        return "the receiver had no fix"
    if not (math.isfinite(fix.latitude) and math.isfinite(fix.longitude)):
        return "its latitude or longitude is not finite"
    if abs(fix.latitude) > 90 or abs(fix.longitude) > 180:
        return "its latitude or longitude is out of range"
    if not math.isfinite(fix.altitude) and not math.isnan(fix.altitude):
        return "its altitude is infinite"
    return None


def read_gps(source: SideReader) -> tuple[list[GpsFix], SideCounts]:
    """Every usable GPS fix of ``source``, in record order per topic, and the count of fixes read and
    left out (``fix_problem``). A NaN altitude (a receiver that gives none) is kept as NaN."""
    fixes, counts = [], SideCounts()
    for topic, msgtype in sorted(source.other_topics.items()):
        if msgtype != NAV_SAT_FIX:
            continue
        for time_ns, msg in source.read_side(topic):
            if msg is None:
                counts.add(UNREADABLE)
                continue
            fix = GpsFix(
                topic,
                int(time_ns),
                float(msg.latitude),
                float(msg.longitude),
                float(msg.altitude),
                int(msg.status.status),
            )
            problem = fix_problem(fix)
            counts.add(problem)
            if problem is None:
                fixes.append(fix)
    return fixes, counts
