"""Bags written with rosbags (and the mcap package) from real frames, read back through a Drive."""

from __future__ import annotations

import numpy as np
import pytest

from common import status
from ingest import RAW_ENCODINGS, IngestConfig, IngestError, WorkUnit, open_drive
from testkit.bagmaker import (
    DRIVE_START_NS,
    PERIOD_NS,
    RECORD_DELAY_NS,
    ImageStream,
    expected_bgr,
    imu_records,
    tusimple_clip,
    write_mcap,
    write_ros1_bag,
    write_ros2_bag,
)

ENCODINGS = [*RAW_ENCODINGS, "jpeg", "png"]
CONTAINERS = ["ros1", "ros1-bz2", "ros1-lz4", "ros2-sqlite3", "ros2-mcap", "mcap"]
N = 3


@pytest.fixture(scope="module")
def clip(shared):
    return tusimple_clip(shared, size=(160, 90))


def write(container, tmp_path, streams, **kw):
    """A recording of the streams in one of CONTAINERS; returns its path."""
    if container.startswith("ros1"):
        compression = container.split("-")[1] if "-" in container else None
        return write_ros1_bag(tmp_path / "drive.bag", streams, compression=compression, **kw)
    if container.startswith("ros2"):
        return write_ros2_bag(tmp_path / "drive", streams, storage=container.split("-")[1], **kw)
    return write_mcap(tmp_path / "drive.mcap", streams, **kw)


def topic_of(encoding):
    return f"/cam_{encoding}/image"


def every_encoding(clip, ros1):
    """One topic per encoding, three frames each, stamps a little apart per topic."""
    streams = []
    for k, encoding in enumerate(ENCODINGS):
        frames = clip[k % 10 : k % 10 + N]
        stamps = [DRIVE_START_NS + i * PERIOD_NS + k * 1000 for i in range(N)]
        streams.append(
            ImageStream(
                topic_of(encoding),
                frames,
                encoding,
                stamps_ns=stamps,
                step_padding=2 * (k % 3),
                bigendian=bool(k % 2),
            )
        )
    return streams, imu_records(25, ros1=ros1)


def check_pixels(frame, source, encoding):
    assert frame.ok, frame.error
    assert frame.image.dtype == np.uint8 and frame.image.shape == (90, 160, 3)
    if encoding == "jpeg":
        assert np.abs(frame.image.astype(int) - source).mean() < 4
    elif encoding.startswith("bayer"):
        assert np.abs(frame.image.astype(int) - source).mean() < 9
    else:
        np.testing.assert_array_equal(frame.image, expected_bgr(source, encoding))


@pytest.mark.parametrize("container", CONTAINERS)
def test_every_encoding_in_every_container(container, clip, tmp_path):
    streams, imu = every_encoding(clip, ros1=container.startswith("ros1"))
    path = write(container, tmp_path, streams, extra=imu)
    with open_drive([path]) as drive:
        assert drive.topics == tuple(sorted(topic_of(e) for e in ENCODINGS))  # the IMU topic is not an image
        assert drive.count() == N * len(ENCODINGS)
        frames = list(drive.frames())
    assert len(frames) == N * len(ENCODINGS)
    log_times = [f.log_time_ns for f in frames]
    assert log_times == sorted(log_times)
    by_stream = {s.topic: s for s in streams}
    for frame in frames:
        stream = by_stream[frame.topic]
        assert frame.source == frame.file == str(path)  # a bag's frames are read from the bag itself
        assert frame.stamp_ns == stream.stamps[frame.index]
        assert frame.log_time_ns == stream.stamps[frame.index] + RECORD_DELAY_NS
        assert frame.encoding == stream.encoding
        assert (frame.width, frame.height) == (160, 90)
        check_pixels(frame, stream.frames[frame.index], stream.encoding)
    for stream in streams:
        assert [f.index for f in frames if f.topic == stream.topic] == list(range(N))


def test_drive_metadata_and_kinds(clip, tmp_path):
    paths = {
        "ros1": write_ros1_bag(tmp_path / "a.bag", ImageStream("/cam", clip[:2])),
        "ros2": write_ros2_bag(tmp_path / "b", ImageStream("/cam", clip[:2]), storage="mcap"),
        "mcap": write_mcap(tmp_path / "c.mcap", ImageStream("/cam", clip[:2], "jpeg")),
    }
    for kind, path in paths.items():
        with open_drive(path) as drive:
            assert drive.source_kind(str(path)) == kind
            expected = "sensor_msgs/msg/CompressedImage" if kind == "mcap" else "sensor_msgs/msg/Image"
            assert drive.message_types(str(path)) == {"/cam": expected}
            assert drive.start_ns == DRIVE_START_NS + RECORD_DELAY_NS
            assert drive.warnings == [] and drive.recovered == {}


@pytest.fixture(scope="module")
def two_cameras(clip, tmp_path_factory):
    """A ROS2 sqlite3 bag: 20 Bayer frames on the right camera, 10 JPEGs at half rate on the left."""
    path = tmp_path_factory.mktemp("two") / "drive"
    right = ImageStream("/top_right_camera/image_raw", clip, "bayer_rggb8")
    left = ImageStream(
        "/top_left_camera/image_color/compressed",
        clip[::2],
        "jpeg",
        stamps_ns=[DRIVE_START_NS + 2 * i * PERIOD_NS + 1 for i in range(10)],
    )
    write_ros2_bag(path, [right, left], extra=imu_records(40, ros1=False))
    return path, right, left


def test_topic_selection(two_cameras):
    path, right, left = two_cameras
    with open_drive([path], IngestConfig(topics=(left.topic,))) as drive:
        frames = list(drive.frames())
    assert drive.topics == (left.topic,)
    assert [f.index for f in frames] == list(range(10)) and {f.topic for f in frames} == {left.topic}
    with pytest.raises(IngestError, match="/nope is not in") as err:
        open_drive([path], IngestConfig(topics=("/nope",)))
    assert right.topic in str(err.value)
    with pytest.raises(IngestError, match="not an image topic"):
        open_drive([path], IngestConfig(topics=("/imu/data",)))


def test_time_window_and_stride_keep_the_indices_of_the_full_topic(two_cameras):
    path, right, left = two_cameras
    t0 = DRIVE_START_NS  # the first message of the drive is an IMU one
    config = IngestConfig(start_s=5 * PERIOD_NS / 1e9 - 1e-6, end_s=15 * PERIOD_NS / 1e9 - 1e-6, every=2)
    with open_drive([path], config) as drive:
        assert drive.start_ns == t0
        frames = list(drive.frames())
        assert drive.count() == len(frames)
    right_idx = [f.index for f in frames if f.topic == right.topic]
    left_idx = [f.index for f in frames if f.topic == left.topic]
    assert right_idx == [6, 8, 10, 12, 14]  # frames 5..14 are in the window, multiples of 2 kept
    assert left_idx == [4, 6]  # left frames 3..7 (at 6..14 periods) are in it
    for f in frames:
        stream = right if f.topic == right.topic else left
        assert f.stamp_ns == stream.stamps[f.index]
        check_pixels(f, stream.frames[f.index], stream.encoding)
    assert [f.log_time_ns for f in frames] == sorted(f.log_time_ns for f in frames)


def test_units_partition_the_selection(two_cameras):
    path, _, _ = two_cameras
    with open_drive([path], IngestConfig(every=3)) as drive:
        everything = [(f.topic, f.index) for f in drive.frames()]
        units = drive.units(max_frames=2)
        assert all(drive.count(u) <= 2 for u in units)
        assert sum(drive.count(u) for u in units) == drive.count() == len(everything) == 7 + 4
        from_units = [(f.topic, f.index) for u in units for f in drive.frames(u)]
        assert sorted(from_units) == sorted(everything)
        # a unit made elsewhere (another process) reads the same frames
        unit = units[1]
        again = open_drive([path], IngestConfig(every=3))
        with again:
            copy = WorkUnit(unit.source, unit.topic, unit.start, unit.stop)
            assert [f.index for f in again.frames(copy)] == [f.index for f in drive.frames(unit)]
        with pytest.raises(ValueError):
            list(drive.frames(WorkUnit("/elsewhere.bag", unit.topic, 0, 1)))


def test_batches_match_frames_and_are_bounded_in_size(two_cameras):
    path, _, _ = two_cameras
    with open_drive([path], IngestConfig()) as drive:
        frames = [(f.topic, f.index) for f in drive.frames()]
        batches = list(drive.batches(batch_size=4))
        assert [len(b) for b in batches] == [4] * 7 + [2]
        assert [(f.topic, f.index) for b in batches for f in b] == frames
        first = next(iter(drive.batches(batch_size=3)))  # leaving early stops the decode thread
        assert len(first) == 3


def test_split_bags_are_one_drive_in_time_order(clip, tmp_path):
    """rosbag record --split names files _0 ... _10; a shell glob sorts _10 before _2."""
    parts = []
    for k in (0, 1, 2, 10):
        stamps = [DRIVE_START_NS + (4 * k + i) * PERIOD_NS for i in range(4)]
        frames = clip[(k % 4) * 4 : (k % 4) * 4 + 4]
        parts.append(
            write_ros1_bag(tmp_path / f"drive_{k}.bag", ImageStream("/cam", frames, "rgb8", stamps_ns=stamps))
        )
    given = sorted(str(p) for p in parts)  # drive_0, drive_1, drive_10, drive_2
    with open_drive(given) as drive:
        assert drive.sources == tuple(str(p) for p in parts)
        frames = list(drive.frames())
        assert [f.stamp_ns for f in frames] == sorted(f.stamp_ns for f in frames)
        assert [(f.source, f.index) for f in frames] == [(str(p), i) for p in parts for i in range(4)]
    # the window is measured from the start of the whole drive, across files
    with open_drive(given, IngestConfig(start_s=6 * PERIOD_NS / 1e9, end_s=9 * PERIOD_NS / 1e9)) as drive:
        assert [(f.source, f.index) for f in drive.frames()] == [
            (str(parts[1]), 2),
            (str(parts[1]), 3),
            (str(parts[2]), 0),
        ]
    with open_drive(given, IngestConfig(order_by_time=False)) as drive:
        assert drive.sources == tuple(given)


def test_real_ros1_bag_written_by_ros(shared):
    """duckietown_compressed.bag was recorded by ROS itself: one JPEG CompressedImage, stamp 0."""
    import cv2
    from rosbags.highlevel import AnyReader

    path = shared / "bags" / "duckietown_compressed.bag"
    with open_drive([path]) as drive:
        assert drive.source_kind(str(path)) == "ros1"
        assert drive.topics == ("/gym/observations",) and drive.count() == 1
        (frame,) = drive.frames()
    assert frame.ok and frame.encoding == "jpeg" and frame.stamp_ns == 0
    assert (frame.width, frame.height) == (123, 124) and frame.image.shape == (124, 123, 3)
    with AnyReader([path]) as reader:  # the independent path: rosbags' own reader, OpenCV's decoder
        ((conn, log_time, raw),) = reader.messages()
        msg = reader.deserialize(raw, conn.msgtype)
    assert frame.log_time_ns == log_time
    np.testing.assert_array_equal(frame.image, cv2.imdecode(msg.data, cv2.IMREAD_COLOR))


@pytest.mark.parametrize(
    "name", ["ros2_malformed_mcap", "ros2_malformed_sqlite3", "ros2_malformed_mcap/test_bag_mcap.mcap"]
)
def test_real_malformed_ros2_bags_give_error_records(shared, name):
    path = shared / "bags" / name
    with open_drive([path]) as drive:
        frames = list(drive.frames())
        assert drive.count() == 4
    assert len(frames) == 4
    raw = [f for f in frames if f.topic == "/test/sensor_msgs/image"]
    compressed = [f for f in frames if f.topic == "/test/sensor_msgs/compressed_image"]
    assert [f.index for f in raw] == [0, 1] and [f.index for f in compressed] == [0, 1]
    for f in raw:
        assert f.status == status.BAD_SIZE and f.image is None
        assert (f.encoding, f.width, f.height) == ("rgb8", 640, 480)
        assert "30 bytes" in f.error and f.stamp_ns > 1_700_000_000 * 10**9
    for f in compressed:
        assert f.status == status.DECODE_ERROR and f.image is None and f.encoding == "jpeg"
