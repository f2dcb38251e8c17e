"""Image folders, single images and videos go through the same path as bags."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from common import status
from ingest import FOLDER_TOPIC, VIDEO_TOPIC, IngestConfig, IngestError, WorkUnit, open_drive
from testkit.bagmaker import TUSIMPLE_CLIP, ImageStream, compress, tusimple_clip, write_ros1_bag


def test_a_tusimple_clip_folder_in_frame_order(shared):
    folder = shared / TUSIMPLE_CLIP
    with open_drive([folder]) as drive:
        assert drive.source_kind(str(folder)) == "folder"
        assert drive.topics == (FOLDER_TOPIC,) and drive.count() == 20
        frames = list(drive.frames())
    assert [f.index for f in frames] == list(range(20))
    for frame in frames:  # 1.jpg, 2.jpg, ... 20.jpg: name order by number, not 1, 10, 11, ...
        expected = cv2.imread(str(folder / f"{frame.index + 1}.jpg"), cv2.IMREAD_COLOR)
        np.testing.assert_array_equal(frame.image, expected)
        # folder_fps 10, from the time the first file was written (a folder carries no time of its own)
        start = (folder / "1.jpg").stat().st_mtime_ns
        assert frame.stamp_ns == frame.log_time_ns == start + frame.index * 100_000_000
        assert (frame.encoding, frame.width, frame.height, frame.source) == ("jpeg", 1280, 720, str(folder))
        assert frame.file == str(folder / f"{frame.index + 1}.jpg")  # the frame's own file (issue 39)


def test_files_not_named_as_images_are_left_out_and_said(shared):
    folder = shared / TUSIMPLE_CLIP  # its 20 frames and TuSimple's label.json
    with open_drive([folder]) as drive:
        assert drive.count() == 20
        assert drive.warnings == [
            f"1 file(s) of {folder} are not images by their names and are left out: label.json"
        ]


def test_folder_window_and_stride_use_the_folder_clock(shared):
    folder = shared / TUSIMPLE_CLIP
    config = IngestConfig(start_s=0.5, end_s=1.5, every=3, folder_fps=20.0)
    with open_drive([folder], config) as drive:
        assert [f.index for f in drive.frames()] == [12, 15, 18]
        assert drive.count() == 3


def test_cityscapes_and_single_images(shared):
    city = shared / "frames/cityscapes/leftImg8bit/val/frankfurt"
    with open_drive([city]) as drive:
        (frame,) = drive.frames()
    assert (frame.width, frame.height, frame.encoding) == (256, 128, "png")
    aveiro = shared / "frames/aveiro/aveiro_street.jpg"
    with open_drive([aveiro]) as drive:
        assert drive.source_kind(str(aveiro)) == "image"
        (frame,) = drive.frames()
    np.testing.assert_array_equal(frame.image, cv2.imread(str(aveiro)))
    with pytest.raises(IngestError, match="leftImg8bit/val/frankfurt"):  # points at where the images are
        open_drive([shared / "frames/cityscapes"])


def test_broken_files_in_a_folder_are_records(shared, tmp_path):
    clip = tusimple_clip(shared, size=(64, 36))
    for i, frame in enumerate(clip[:4]):
        (tmp_path / f"frame_{i}.png").write_bytes(compress(frame, "png"))
    (tmp_path / "frame_1.png").write_bytes(compress(clip[1], "png")[:300])  # cut short
    (tmp_path / "frame_2.png").write_bytes(b"this is not a png")
    (tmp_path / "notes.txt").write_text("not an image, not counted")
    with open_drive([tmp_path]) as drive:
        frames = list(drive.frames())
    assert [f.status for f in frames] == ["ok", status.DECODE_ERROR, status.DECODE_ERROR, "ok"]
    assert "frame_1.png" in frames[1].error and frames[1].image is None
    np.testing.assert_array_equal(frames[3].image, clip[3])


def test_symlinks_that_lead_nowhere_in_a_folder_are_rows_not_silence(shared, tmp_path):
    clip = tusimple_clip(shared, size=(64, 36))
    (tmp_path / "a.png").write_bytes(compress(clip[0], "png"))
    (tmp_path / "b.png").symlink_to(tmp_path / "gone.png")  # dangling
    (tmp_path / "c.png").symlink_to(tmp_path / "c.png")  # a loop
    (tmp_path / "d.png").symlink_to(tmp_path / "a.png")  # a good one
    (tmp_path / "notes").symlink_to(tmp_path / "nowhere")  # not an image by its name: said, left out
    with open_drive([tmp_path]) as drive:
        frames = list(drive.frames())
        warnings = list(drive.warnings)
    assert [f.status for f in frames] == ["ok", status.READ_ERROR, status.READ_ERROR, "ok"]
    assert frames[1].error == "b.png cannot be read (No such file or directory)"
    assert frames[2].error == "c.png cannot be read (Too many levels of symbolic links)"
    np.testing.assert_array_equal(frames[3].image, clip[0])
    assert warnings == [f"1 file(s) of {tmp_path} are not images by their names and are left out: notes"]


@pytest.fixture(scope="module")
def video(shared, tmp_path_factory):
    """A lossless (FFV1) 20 fps video of the TuSimple clip."""
    clip = tusimple_clip(shared, size=(160, 90))
    path = tmp_path_factory.mktemp("video") / "clip.mkv"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 20.0, (160, 90))
    for frame in clip:
        writer.write(frame)
    writer.release()
    return path, clip


def test_a_video_file(video):
    path, clip = video
    with open_drive([path]) as drive:
        assert drive.source_kind(str(path)) == "video" and drive.topics == (VIDEO_TOPIC,)
        frames = list(drive.frames())
        assert drive.count() == 20
    assert [f.index for f in frames] == list(range(20))
    for frame, source in zip(frames, clip, strict=True):
        np.testing.assert_array_equal(frame.image, source)
        start = path.stat().st_mtime_ns  # the video's own time: its file's
        assert frame.stamp_ns == start + frame.index * 50_000_000 and frame.encoding.lower() == "ffv1"


def test_video_units_read_the_same_frames(video):
    path, clip = video
    with open_drive([path], IngestConfig(every=2)) as drive:
        units = drive.units(max_frames=3)
        assert [(u.start, u.stop) for u in units] == [(0, 6), (6, 12), (12, 18), (18, 20)]
        for unit in units:
            for frame in drive.frames(unit):
                np.testing.assert_array_equal(frame.image, clip[frame.index])
        assert [f.index for f in drive.frames(WorkUnit(str(path), VIDEO_TOPIC, 13, 17))] == [14, 16]


def test_a_video_that_is_not_one(tmp_path):
    fake = tmp_path / "drive.mp4"
    fake.write_bytes(b"\0\0\0\x18ftypmp42" + bytes(64))
    with pytest.raises(IngestError, match=r"drive\.mp4"):
        open_drive([fake])


def test_bags_and_folders_in_one_drive(shared, tmp_path):
    clip = tusimple_clip(shared, size=(64, 36))
    folder = shared / TUSIMPLE_CLIP
    bag = write_ros1_bag(tmp_path / "a.bag", ImageStream("/cam", clip[:3]))
    with open_drive([folder, bag], IngestConfig(end_s=0.25)) as drive:
        assert drive.sources == (str(bag), str(folder))  # ROS inputs first, by time
        assert [(f.source, f.index) for f in drive.frames()] == [(str(bag), i) for i in range(3)] + [
            (str(folder), i) for i in range(3)
        ]
    with open_drive([bag, folder], IngestConfig(topics=("/cam",))) as drive:
        assert drive.count() == 3
        assert any("none of the selected topics" in w for w in drive.warnings)


def test_a_start_time_given_stamps_folders_and_videos_from_it(shared, video):
    folder = shared / TUSIMPLE_CLIP
    config = IngestConfig(start_time_s=1_765_000_000.5, folder_fps=20.0)
    for path in (folder, video[0]):
        with open_drive([path], config) as drive:
            frames = list(drive.frames())
        assert frames[0].stamp_ns == 1_765_000_000_500_000_000
        assert frames[1].stamp_ns - frames[0].stamp_ns == 50_000_000  # 20 frames/s, both
    windowed = IngestConfig(start_time_s=1e9, start_s=0.5, end_s=1.5, every=3, folder_fps=20.0)
    with open_drive([folder], windowed) as drive:
        assert [f.index for f in drive.frames()] == [12, 15, 18]  # the window is still from its start
