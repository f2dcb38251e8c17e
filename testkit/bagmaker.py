"""Real recordings for tests, written with ``rosbags`` (and the ``mcap`` package) from real frames.

Frames come from ``../shared/frames`` and are never copied into the project: tests write their bags
into pytest's ``tmp_path``. Everything here is reusable by other stages' tests::

    from testkit.bagmaker import ImageStream, tusimple_clip, write_ros1_bag
    frames = tusimple_clip(shared, size=(320, 180))
    bag = write_ros1_bag(tmp_path / "drive.bag", ImageStream("/cam/image_raw", frames, "bayer_rggb8"))

Raw encodings are made from BGR uint8 frames: 16-bit forms hold ``v * 257`` (so ``>> 8`` gives ``v``
back), Bayer forms are a mosaic of the frame in ROS's pattern order (``rggb``: R G / G B).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np
from mcap.writer import Writer as McapFileWriter
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

from synthetic.mosaic import bayer_mosaic

ROS1_STORE = get_typestore(Stores.ROS1_NOETIC)
ROS2_STORE = get_typestore(Stores.LATEST)

RAW_IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
COMPRESSED = ("jpeg", "png")

DRIVE_START_NS = 1_600_000_000_123_456_789
"""Default stamp of the first frame."""
PERIOD_NS = 66_666_667
"""Default frame period (15 fps, the Flea3's rate)."""
RECORD_DELAY_NS = 4_000_000
"""Default record time after the header stamp."""

TUSIMPLE_CLIP = "frames/tusimple/clip_0601_1494452927854312215"
AVEIRO = "frames/aveiro/aveiro_street.jpg"


# -- frames -------------------------------------------------------------------------------------------


def load_frame(shared: Path, relative: str = AVEIRO, size: tuple[int, int] | None = None) -> np.ndarray:
    """One real frame from ``shared`` as BGR uint8, resized to ``size`` (width, height) if given."""
    image = cv2.imread(str(shared / relative), cv2.IMREAD_COLOR)
    if image is None:
        raise FileNotFoundError(shared / relative)
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA) if size else image


def tusimple_clip(shared: Path, size: tuple[int, int] | None = None) -> list[np.ndarray]:
    """The 20 frames of a real TuSimple clip (1280x720), in time order (1.jpg ... 20.jpg)."""
    return [load_frame(shared, f"{TUSIMPLE_CLIP}/{i}.jpg", size) for i in range(1, 21)]


def gray(bgr: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)


def pixels_for(bgr: np.ndarray, encoding: str) -> np.ndarray:
    """The pixel array (uint8 or uint16, native order) a raw ``encoding`` of the frame holds."""
    bits = 16 if encoding.endswith("16") else 8
    base = encoding[:-2] if bits == 16 else encoding[:-1]
    if base == "bgr":
        out = bgr
    elif base == "rgb":
        out = bgr[:, :, ::-1]
    elif base in ("bgra", "rgba"):
        alpha = np.full((*bgr.shape[:2], 1), 77, np.uint8)  # not opaque: it must be dropped, not blended
        out = np.concatenate([bgr if base == "bgra" else bgr[:, :, ::-1], alpha], axis=2)
    elif base == "mono":
        out = gray(bgr)
    elif base.startswith("bayer_"):
        out = bayer_mosaic(bgr, base[len("bayer_") :])
    else:
        raise ValueError(f"bagmaker cannot make encoding {encoding!r}")
    out = np.ascontiguousarray(out)
    return out.astype(np.uint16) * 257 if bits == 16 else out


def expected_bgr(bgr: np.ndarray, encoding: str) -> np.ndarray:
    """What decoding a lossless, non-Bayer encoding of the frame must give back exactly."""
    if encoding.startswith("mono"):
        return np.repeat(gray(bgr)[:, :, None], 3, axis=2)
    return bgr


def raw_data(
    bgr: np.ndarray, encoding: str, *, step_padding: int = 0, bigendian: bool = False
) -> tuple[bytes, int]:
    """Serialized image rows of ``encoding`` (each padded by ``step_padding`` bytes) and the step."""
    pixels = pixels_for(bgr, encoding)
    if pixels.dtype == np.uint16:
        pixels = pixels.astype(">u2" if bigendian else "<u2")
    rows = pixels.reshape(pixels.shape[0], -1).view(np.uint8)
    step = rows.shape[1] + step_padding
    padded = np.full((rows.shape[0], step), 0xA5, np.uint8)  # padding bytes that would show if used
    padded[:, : rows.shape[1]] = rows
    return padded.tobytes(), step


# -- messages -----------------------------------------------------------------------------------------


def _store(ros1: bool) -> Any:
    return ROS1_STORE if ros1 else ROS2_STORE


def _header(stamp_ns: int, frame_id: str, ros1: bool, seq: int = 0) -> Any:
    store = _store(ros1)
    stamp = store.types["builtin_interfaces/msg/Time"](
        sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000
    )
    header = store.types["std_msgs/msg/Header"]
    return header(seq=seq, stamp=stamp, frame_id=frame_id) if ros1 else header(stamp=stamp, frame_id=frame_id)


def image_message(
    bgr: np.ndarray,
    encoding: str,
    stamp_ns: int,
    *,
    ros1: bool,
    frame_id: str = "camera",
    step_padding: int = 0,
    bigendian: bool = False,
    seq: int = 0,
) -> Any:
    """A ``sensor_msgs/Image`` of the frame in ``encoding``."""
    data, step = raw_data(bgr, encoding, step_padding=step_padding, bigendian=bigendian)
    return _store(ros1).types[RAW_IMAGE](
        header=_header(stamp_ns, frame_id, ros1, seq),
        height=bgr.shape[0],
        width=bgr.shape[1],
        encoding=encoding,
        is_bigendian=int(bigendian),
        step=step,
        data=np.frombuffer(data, np.uint8),
    )


def compress(bgr: np.ndarray, fmt: str, quality: int = 95) -> bytes:
    """JPEG or PNG bytes of the frame."""
    params = [cv2.IMWRITE_JPEG_QUALITY, quality] if fmt == "jpeg" else []
    ok, buf = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", bgr, params)
    assert ok
    return buf.tobytes()


def compressed_message(
    bgr: np.ndarray,
    fmt: str,
    stamp_ns: int,
    *,
    ros1: bool,
    frame_id: str = "camera",
    quality: int = 95,
    seq: int = 0,
) -> Any:
    """A ``sensor_msgs/CompressedImage`` of the frame (``fmt`` ``"jpeg"`` or ``"png"``)."""
    return _store(ros1).types[COMPRESSED_IMAGE](
        header=_header(stamp_ns, frame_id, ros1, seq),
        format=fmt,
        data=np.frombuffer(compress(bgr, fmt, quality), np.uint8),
    )


def serialize(msg: Any, msgtype: str, ros1: bool) -> bytes:
    store = _store(ros1)
    return bytes(store.serialize_ros1(msg, msgtype) if ros1 else store.serialize_cdr(msg, msgtype))


# -- streams and bags ---------------------------------------------------------------------------------


def default_stamps(count: int, start_ns: int = DRIVE_START_NS, period_ns: int = PERIOD_NS) -> list[int]:
    return [start_ns + i * period_ns for i in range(count)]


@dataclass
class ImageStream:
    """The frames of one image topic: ``encoding`` is a raw encoding, or ``"jpeg"``/``"png"``."""

    topic: str
    frames: Sequence[np.ndarray]
    encoding: str = "bgr8"
    stamps_ns: Sequence[int] | None = None
    """Header stamps; default ``DRIVE_START_NS + i * PERIOD_NS``."""
    log_times_ns: Sequence[int] | None = None
    """Record times; default the stamps plus ``RECORD_DELAY_NS``."""
    step_padding: int = 0
    bigendian: bool = False
    frame_id: str = "camera"
    quality: int = 95

    @property
    def msgtype(self) -> str:
        return COMPRESSED_IMAGE if self.encoding in COMPRESSED else RAW_IMAGE

    @property
    def stamps(self) -> list[int]:
        return list(self.stamps_ns) if self.stamps_ns is not None else default_stamps(len(self.frames))

    @property
    def log_times(self) -> list[int]:
        if self.log_times_ns is not None:
            return list(self.log_times_ns)
        return [s + RECORD_DELAY_NS for s in self.stamps]

    def serialized(self, ros1: bool) -> list[tuple[int, bytes]]:
        """(record time, serialized message) of each frame."""
        out = []
        for i, (frame, stamp, log_time) in enumerate(
            zip(self.frames, self.stamps, self.log_times, strict=True)
        ):
            if self.encoding in COMPRESSED:
                msg = compressed_message(
                    frame,
                    self.encoding,
                    stamp,
                    ros1=ros1,
                    frame_id=self.frame_id,
                    quality=self.quality,
                    seq=i,
                )
            else:
                msg = image_message(
                    frame,
                    self.encoding,
                    stamp,
                    ros1=ros1,
                    frame_id=self.frame_id,
                    step_padding=self.step_padding,
                    bigendian=self.bigendian,
                    seq=i,
                )
            out.append((log_time, serialize(msg, self.msgtype, ros1)))
        return out


class RawRecord(NamedTuple):
    """A message given as bytes (malformed images, other topics such as IMU)."""

    topic: str
    msgtype: str
    data: bytes
    log_time_ns: int


def imu_records(
    count: int, ros1: bool, start_ns: int = DRIVE_START_NS, period_ns: int = 10_000_000
) -> list[RawRecord]:
    """``sensor_msgs/Imu`` messages, a non-image topic beside the cameras."""
    store = _store(ros1)
    imu = store.types["sensor_msgs/msg/Imu"]
    quat = store.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    vec = store.types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=9.81)
    cov = np.zeros(9, np.float64)
    out = []
    for i in range(count):
        t = start_ns + i * period_ns
        msg = imu(
            header=_header(t, "imu", ros1),
            orientation=quat,
            orientation_covariance=cov,
            angular_velocity=vec,
            angular_velocity_covariance=cov,
            linear_acceleration=vec,
            linear_acceleration_covariance=cov,
        )
        out.append(
            RawRecord("/imu/data", "sensor_msgs/msg/Imu", serialize(msg, "sensor_msgs/msg/Imu", ros1), t)
        )
    return out


def gps_records(
    count: int,
    ros1: bool,
    start_ns: int = DRIVE_START_NS,
    period_ns: int = 100_000_000,
    start: tuple[float, float] = (40.6303, -8.6575),
    step: tuple[float, float] = (1e-5, 2e-5),
    topic: str = "/gps/fix",
) -> list[RawRecord]:
    """``sensor_msgs/NavSatFix`` messages along a straight line from ``start`` (Aveiro's campus)."""
    points = [(start[0] + i * step[0], start[1] + i * step[1], 0) for i in range(count)]
    return fix_records(points, ros1, start_ns, period_ns, topic)


def fix_records(
    points: Sequence[tuple[float, float, int]],
    ros1: bool,
    start_ns: int = DRIVE_START_NS,
    period_ns: int = 100_000_000,
    topic: str = "/gps/fix",
) -> list[RawRecord]:
    """``sensor_msgs/NavSatFix`` messages of the given (latitude, longitude, status), ``period_ns`` apart
    (NaN, infinite or out-of-range values as a receiver without a fix may publish them)."""
    store = _store(ros1)
    fix, status = store.types["sensor_msgs/msg/NavSatFix"], store.types["sensor_msgs/msg/NavSatStatus"]
    out = []
    for i, (latitude, longitude, state) in enumerate(points):
        t = start_ns + i * period_ns
        msg = fix(
            header=_header(t, "gps", ros1),
            status=status(status=state, service=1),
            latitude=latitude,
            longitude=longitude,
            altitude=10.0,
            position_covariance=np.zeros(9, np.float64),
            position_covariance_type=0,
        )
        out.append(
            RawRecord(
                topic, "sensor_msgs/msg/NavSatFix", serialize(msg, "sensor_msgs/msg/NavSatFix", ros1), t
            )
        )
    return out


def camera_info_records(
    image_topic: str,
    times_ns: list[int],
    size: tuple[int, int],
    ros1: bool,
    frame_id: str = "camera",
    *,
    focal: float = 800.0,
    d: np.ndarray | None = None,
    k: np.ndarray | None = None,
    topic: str | None = None,
) -> list[RawRecord]:
    """``sensor_msgs/CameraInfo`` beside an image topic (``/ns/camera_info``), one per frame time, of a
    camera of focal length ``focal`` (``d`` and ``k`` replace the distortion and the intrinsics: a
    hostile driver's; ``topic`` another topic than the image topic's sibling)."""
    store = _store(ros1)
    info = store.types["sensor_msgs/msg/CameraInfo"]
    roi = store.types["sensor_msgs/msg/RegionOfInterest"](
        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
    )
    w, h = size
    k = np.array([focal, 0, w / 2, 0, focal, h / 2, 0, 0, 1]) if k is None else k
    p = np.array([focal, 0, w / 2, 0, 0, focal, h / 2, 0, 0, 0, 1, 0])
    d = np.zeros(5) if d is None else d
    fields = (
        {"D": d, "K": k, "R": np.eye(3).ravel(), "P": p}
        if ros1
        else {"d": d, "k": k, "r": np.eye(3).ravel(), "p": p}
    )
    topic = topic or image_topic.rsplit("/", 1)[0] + "/camera_info"
    out = []
    for t in times_ns:
        msg = info(
            header=_header(t, frame_id, ros1),
            height=h,
            width=w,
            distortion_model="plumb_bob",
            binning_x=0,
            binning_y=0,
            roi=roi,
            **fields,
        )
        out.append(
            RawRecord(
                topic, "sensor_msgs/msg/CameraInfo", serialize(msg, "sensor_msgs/msg/CameraInfo", ros1), t
            )
        )
    return out


def _records(
    streams: ImageStream | Iterable[ImageStream], extra: Iterable[RawRecord], ros1: bool
) -> list[RawRecord]:
    if isinstance(streams, ImageStream):
        streams = [streams]
    records = [
        RawRecord(s.topic, s.msgtype, data, log_time)
        for s in streams
        for log_time, data in s.serialized(ros1)
    ]
    records.extend(extra)
    records.sort(key=lambda r: r.log_time_ns)  # stable: equal times keep their given order
    return records


def _write_records(writer: Any, records: Sequence[RawRecord], typestore: Any) -> None:
    """Write records through a rosbags writer, one connection per (topic, type)."""
    conns: dict[tuple[str, str], Any] = {}
    for rec in records:
        key = (rec.topic, rec.msgtype)
        if key not in conns:
            conns[key] = writer.add_connection(rec.topic, rec.msgtype, typestore=typestore)
        writer.write(conns[key], rec.log_time_ns, rec.data)


def write_ros1_bag(
    path: Path,
    streams: ImageStream | Iterable[ImageStream],
    *,
    compression: str | None = None,
    extra: Iterable[RawRecord] = (),
    chunk_threshold: int | None = None,
) -> Path:
    """A ROS1 bag of the streams and extra records; ``compression`` ``None``, ``"bz2"`` or ``"lz4"``."""
    records = _records(streams, extra, ros1=True)
    writer = Ros1Writer(path)
    if compression:
        writer.set_compression(Ros1Writer.CompressionFormat[compression.upper()])
    if chunk_threshold:
        writer.chunk_threshold = chunk_threshold
    with writer:
        _write_records(writer, records, ROS1_STORE)
    return path


def write_ros2_bag(
    path: Path,
    streams: ImageStream | Iterable[ImageStream],
    *,
    storage: str = "sqlite3",
    extra: Iterable[RawRecord] = (),
) -> Path:
    """A ROS2 bag folder (``storage`` ``"sqlite3"`` or ``"mcap"``) with ``metadata.yaml``."""
    records = _records(streams, extra, ros1=False)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Ros2Writer(path, version=9, storage_plugin=plugin) as writer:
        _write_records(writer, records, ROS2_STORE)
    return path


def write_mcap(
    path: Path, streams: ImageStream | Iterable[ImageStream], *, extra: Iterable[RawRecord] = ()
) -> Path:
    """A plain ``.mcap`` file with ROS2 (CDR) messages, written by the ``mcap`` package, not rosbags."""
    records = _records(streams, extra, ros1=False)
    with path.open("wb") as bio:
        writer = McapFileWriter(bio)
        writer.start(profile="ros2", library="testkit.bagmaker")
        schemas: dict[str, int] = {}
        channels: dict[tuple[str, str], int] = {}
        for rec in records:
            if rec.msgtype not in schemas:
                msgdef, _ = ROS2_STORE.generate_msgdef(rec.msgtype, ros_version=2)
                schemas[rec.msgtype] = writer.register_schema(
                    name=rec.msgtype, encoding="ros2msg", data=msgdef.encode()
                )
            key = (rec.topic, rec.msgtype)
            if key not in channels:
                channels[key] = writer.register_channel(
                    topic=rec.topic, message_encoding="cdr", schema_id=schemas[rec.msgtype]
                )
            writer.add_message(
                channels[key], log_time=rec.log_time_ns, data=rec.data, publish_time=rec.log_time_ns
            )
        writer.finish()
    return path


def truncated_copy(src: Path, dst: Path, size: int) -> Path:
    """The first ``size`` bytes of ``src`` (a recording cut by a power loss)."""
    with src.open("rb") as fin, dst.open("wb") as fout:
        fout.write(fin.read(size))
    return dst
