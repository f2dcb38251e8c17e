"""Bad inputs: one clear sentence naming the path, a non-zero exit, no traceback; bad messages become
records, never a crash and never a silent skip."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer as McapFileWriter

from common import status
from ingest import IngestConfig, IngestConfigError, IngestError, open_drive
from ingest.cli import main
from testkit.bagmaker import (
    RECORD_DELAY_NS,
    ROS1_STORE,
    ImageStream,
    RawRecord,
    default_stamps,
    image_message,
    imu_records,
    serialize,
    tusimple_clip,
    write_ros1_bag,
    write_ros2_bag,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def clip(shared):
    return tusimple_clip(shared, size=(64, 36))


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "ingest", *map(str, args)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )


def bad_inputs(tmp_path, clip):
    """Each bad input with the words its error must contain."""
    text = tmp_path / "notes.bag"
    text.write_text("these are not the bags you are looking for\n")
    empty_file = tmp_path / "zero.bag"
    empty_file.write_bytes(b"")
    empty_dir = tmp_path / "empty"
    empty_dir.mkdir()
    imu_only = write_ros1_bag(tmp_path / "imu.bag", [], extra=imu_records(5, ros1=True))
    imu_only2 = write_ros2_bag(tmp_path / "imu2", [], extra=imu_records(5, ros1=False))
    no_meta = write_ros2_bag(tmp_path / "no_meta", ImageStream("/cam", clip[:2]))
    (no_meta / "metadata.yaml").unlink()
    bad_meta = write_ros2_bag(tmp_path / "bad_meta", ImageStream("/cam", clip[:2]))
    (bad_meta / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    db3 = next(write_ros2_bag(tmp_path / "lone", ImageStream("/cam", clip[:2])).glob("*.db3"))
    other_profile = tmp_path / "protobuf.mcap"
    with other_profile.open("wb") as bio:
        writer = McapFileWriter(bio)
        writer.start(profile="", library="test")
        writer.finish()
    old_bag = tmp_path / "old.bag"
    old_bag.write_bytes(b"#ROSBAG V1.2\n" + bytes(100))
    return [
        (tmp_path / "missing.bag", "does not exist"),
        (text, "is not a ROS1 bag, ROS2 bag, MCAP file"),
        (empty_file, "is an empty file"),
        (empty_dir, "is an empty folder"),
        (imu_only, "has no image topic"),
        (imu_only2, "has no image topic"),
        (no_meta, "has no metadata.yaml"),
        (bad_meta, "is not a readable ROS2 bag"),
        (db3, "pass its bag folder"),
        (other_profile, "is not a readable ROS2 MCAP file"),
        (old_bag, "format version 1.2"),
    ]


def test_bad_inputs_raise_one_sentence_naming_the_path(tmp_path, clip):
    for path, words in bad_inputs(tmp_path, clip):
        with pytest.raises(IngestError) as err:
            open_drive([path])
        message = str(err.value)
        assert str(path) in message and words in message, message
        assert message.endswith(".") and "\n" not in message
    with pytest.raises(IngestError, match="/imu/data"):  # says what the bag has instead
        open_drive([tmp_path / "imu.bag"])


def test_bad_inputs_exit_non_zero_without_a_traceback(tmp_path, clip, capsys):
    cases = bad_inputs(tmp_path, clip)
    for path, words in cases[:2]:  # as a process: exit status and stderr as the user sees them
        result = run_cli(path)
        assert result.returncode == 3  # could not run (issue 38: one exit table for every command)
        assert "Traceback" not in result.stderr
        (line,) = result.stderr.strip().splitlines()
        assert line.startswith(f"python -m ingest: error: {path} ") and words in line
    for path, words in cases[2:]:
        assert main([str(path)]) == 3
        (line,) = capsys.readouterr().err.strip().splitlines()
        assert line.startswith(f"python -m ingest: error: {path} ") and words in line
    assert main([str(ROOT / "pyproject.toml"), "--every", "0"]) == 2
    assert "every must be >= 1" in capsys.readouterr().err


def test_unreadable_folder(tmp_path, clip, monkeypatch):
    folder = tmp_path / "locked"
    folder.mkdir()
    if os.geteuid() == 0:  # root reads any folder: make the OS answer as it does for a user
        real = Path.iterdir

        def iterdir(self):
            if self == folder:
                raise PermissionError(13, "Permission denied", str(self))
            return real(self)

        monkeypatch.setattr(Path, "iterdir", iterdir)
    else:
        folder.chmod(0)
    try:
        with pytest.raises(IngestError, match="cannot be read") as err:
            open_drive([folder])
        assert str(folder) in str(err.value)
    finally:
        folder.chmod(0o755)


def test_config_and_call_mistakes():
    with pytest.raises(IngestConfigError):
        IngestConfig(every=0)
    with pytest.raises(IngestConfigError):
        IngestConfig(start_s=10, end_s=5)
    with pytest.raises(IngestError, match="No input"):
        open_drive([])


def test_the_same_input_twice(tmp_path, clip):
    bag = write_ros1_bag(tmp_path / "a.bag", ImageStream("/cam", clip[:2]))
    with pytest.raises(IngestError, match="given twice"):
        open_drive([bag, bag])


def test_undecodable_messages_are_records_in_place(tmp_path, clip):
    """Garbled bytes, a short image, an unknown encoding and a broken JPEG between good frames."""
    good = ImageStream("/cam", clip[:6], "bgr8")
    stamps = default_stamps(6)
    t = [s + RECORD_DELAY_NS + 1000 for s in stamps]  # right after good frames 0..5
    short = image_message(clip[0], "rgb8", stamps[1], ros1=True)
    short.data = short.data[:100]
    odd = image_message(clip[0], "bgr8", stamps[2], ros1=True)
    odd.encoding = "yuv422"
    jpeg = ROS1_STORE.types["sensor_msgs/msg/CompressedImage"](
        header=short.header, format="jpeg", data=np.frombuffer(b"\xff\xd8\xff\xe0 broken", np.uint8)
    )
    image, compressed = "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"
    extra = [
        RawRecord("/cam", image, b"\x01\x02\x03", t[0]),
        RawRecord("/cam", image, serialize(short, image, True), t[1]),
        RawRecord("/cam", image, serialize(odd, image, True), t[2]),
        RawRecord("/cam/compressed", compressed, serialize(jpeg, compressed, True), t[3]),
    ]
    bag = write_ros1_bag(tmp_path / "bad.bag", good, extra=extra)
    with open_drive([bag]) as drive:
        assert drive.count() == 10
        frames = list(drive.frames())
    cam = [f for f in frames if f.topic == "/cam"]
    assert [f.index for f in cam] == list(range(9))
    assert [f.status for f in cam] == [
        "ok",
        status.BAD_MESSAGE,
        "ok",
        status.BAD_SIZE,
        "ok",
        status.BAD_ENCODING,
        "ok",
        "ok",
        "ok",
    ]
    assert all(f.image is None and f.error for f in cam if not f.ok)
    assert "3 bytes do not deserialize" in cam[1].error
    assert (cam[3].encoding, cam[3].width, cam[3].height, cam[3].stamp_ns) == ("rgb8", 64, 36, stamps[1])
    assert "yuv422" in cam[5].error
    (broken,) = [f for f in frames if f.topic == "/cam/compressed"]
    assert broken.status == status.DECODE_ERROR and broken.encoding == "jpeg"
    good_frames = [f for f in cam if f.ok]
    for frame, source in zip(good_frames, clip[:6], strict=True):
        np.testing.assert_array_equal(frame.image, source)
