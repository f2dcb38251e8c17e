"""Synthetic drives as ROS1 bags: they read back through ``ingest`` like a recorded ATLASCAR2 drive."""

from __future__ import annotations

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest
from rosbags.rosbag1 import Reader
from rosbags.typesys import Stores, get_typestore

from ingest import IngestConfig, decode_raw, open_drive
from synthetic import (
    DEFAULT_CONFIG,
    SyntheticError,
    bayer_mosaic,
    drive_scene,
    render_frame,
    write_drive,
)
from synthetic.cli import main

SEED = 9
SIZE = (320, 180)
FRAMES = 6
TOPIC = "/top_right_camera/image_raw"


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    folder = tmp_path_factory.mktemp("synthetic")
    written = write_drive(folder / "drive.bag", FRAMES, SEED, SIZE, truth_dir=folder / "truth")
    rendered = [render_frame(drive_scene(SEED, i), SIZE) for i in range(FRAMES)]
    return written, rendered


def test_the_bag_reads_back_through_ingest_with_its_stamps(drive):
    written, rendered = drive
    with open_drive([str(written.path)], IngestConfig()) as d:
        assert d.topics == (TOPIC,)  # camera_info is beside it, not an image topic
        assert d.count() == FRAMES
        frames = [f for batch in d.batches() for f in batch]
    # 15 fps without drift: frame i at i/15 s, to the nanosecond
    assert [f.stamp_ns for f in frames] == [
        DEFAULT_CONFIG.start_ns + round(i * 10**9 / 15) for i in range(FRAMES)
    ]
    assert [f.stamp_ns for f in frames] == list(written.stamps_ns)
    for f, truth in zip(frames, rendered, strict=True):
        assert f.ok and f.encoding == "bayer_rggb8" and (f.width, f.height) == SIZE
        diff = np.abs(f.image.astype(int) - truth.bgr.astype(int))
        assert diff.mean() < 6  # demosaicing loses a little at edges, nothing more
        swapped = np.abs(f.image[:, :, ::-1].astype(int) - truth.bgr.astype(int)).mean()
        assert swapped > diff.mean() + 3  # and red and blue are where they belong


def test_camera_info_carries_the_intrinsics_used(drive):
    written, rendered = drive
    store = get_typestore(Stores.ROS1_NOETIC)
    infos, images = [], []
    with Reader(written.path) as reader:
        assert {c.topic for c in reader.connections} == {TOPIC, "/top_right_camera/camera_info"}
        for conn, _, raw in reader.messages():
            msg = store.deserialize_ros1(raw, conn.msgtype)
            (infos if conn.msgtype.endswith("CameraInfo") else images).append(msg)
    assert len(infos) == len(images) == FRAMES
    for info, image, truth in zip(infos, images, rendered, strict=True):
        assert (info.width, info.height) == SIZE
        assert np.allclose(info.K.reshape(3, 3), truth.camera_matrix)
        assert np.allclose(info.P.reshape(3, 4)[:, :3], truth.camera_matrix) and not info.D.any()
        assert info.header.stamp == image.header.stamp and info.header.frame_id == image.header.frame_id
    assert b"compression=lz4" in written.path.read_bytes()


def test_the_truth_folder_holds_every_frames_truth(drive):
    written, rendered = drive
    folder = written.truth_dir
    labels = [json.loads(line) for line in (folder / "labels.json").read_text().splitlines()]
    assert len(labels) == FRAMES
    for i, truth in enumerate(rendered):
        name = f"{i:06d}"
        classes = cv2.imread(str(folder / f"{name}_trainIds.png"), cv2.IMREAD_UNCHANGED)
        lanes = cv2.imread(str(folder / f"{name}_lanes.png"), cv2.IMREAD_UNCHANGED)
        road = cv2.imread(str(folder / f"{name}_road.png"), cv2.IMREAD_UNCHANGED)
        assert np.array_equal(classes, truth.class_map) and np.array_equal(lanes, truth.lane_instances)
        assert np.array_equal(road > 0, truth.road_mask)
        assert labels[i]["raw_file"] == name and labels[i]["stamp_ns"] == written.stamps_ns[i]
        assert (
            labels[i]["lanes"] == truth.lanes.tolist() and labels[i]["h_samples"] == truth.h_samples.tolist()
        )
    description = json.loads((folder / "drive.json").read_text())
    assert (
        description["seed"] == SEED and description["frames"] == FRAMES and description["size"] == list(SIZE)
    )


def test_the_mosaic_is_rggb():
    frame = render_frame(drive_scene(SEED, 0), SIZE).bgr
    raw = bayer_mosaic(frame)
    assert np.array_equal(raw[0::2, 0::2], frame[0::2, 0::2, 2]) and np.array_equal(
        raw[1::2, 1::2], frame[1::2, 1::2, 0]
    )
    flat = np.empty((8, 8, 3), np.uint8)
    flat[:] = (30, 120, 220)  # BGR: a flat colour demosaics to itself
    back = decode_raw("bayer_rggb8", 8, 8, 8, False, bayer_mosaic(flat).tobytes())
    assert np.array_equal(back[2:-2, 2:-2], flat[2:-2, 2:-2])
    with pytest.raises(SyntheticError):
        bayer_mosaic(frame, "rgbg")


def test_the_command_writes_a_drive(tmp_path, capsys):
    out = tmp_path / "cli.bag"
    assert main([str(out), "--frames", "3", "--seed", "2", "--size", "160x96", "--quiet"]) == 0
    assert "3 frames 160x96" in capsys.readouterr().out
    with open_drive([str(out)], IngestConfig()) as d:
        assert d.count() == 3
    assert not (tmp_path / "cli.bag.part").exists()


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--frames", "0"], "at least 1 frame"),
        (["--frames", "2", "--size", "161x96"], "even width and height"),
        (["--frames", "2", "--size", "8x8"], "at least 16x16"),
        (["--frames", "2", "--fps", "0"], "fps"),
        (["--frames", "2", "--topic", "camera"], "absolute ROS name"),
    ],
)
def test_bad_requests_are_one_sentence(tmp_path, capsys, args, words):
    assert main([str(tmp_path / "x.bag"), *args, "--quiet"]) == 3  # issue 38: the one exit table
    err = capsys.readouterr().err.strip()
    assert err.startswith("python -m synthetic: error: ") and words in err
    assert "\n" not in err and "Traceback" not in err
    assert not (tmp_path / "x.bag").exists()


def test_existing_bags_and_missing_folders_are_refused(tmp_path, capsys):
    out = tmp_path / "taken.bag"
    out.write_bytes(b"not mine")
    assert main([str(out), "--frames", "1", "--size", "64x48", "--quiet"]) == 3
    assert "already exists" in capsys.readouterr().err and out.read_bytes() == b"not mine"
    assert main([str(out), "--frames", "1", "--size", "64x48", "--quiet", "--force"]) == 0
    with pytest.raises(SyntheticError, match="does not exist"):
        write_drive(tmp_path / "nowhere" / "d.bag", 1, 0, (64, 48))


def test_a_drive_at_another_rate_keeps_its_world(tmp_path):
    """At 30 fps frame 2i is where frame i was at 15 fps: time, not frame count, moves the car."""
    config = replace(DEFAULT_CONFIG, fps=30.0)
    assert drive_scene(SEED, 20, config).road.odometer_m == pytest.approx(
        drive_scene(SEED, 10).road.odometer_m
    )
    written = write_drive(tmp_path / "fast.bag", 2, SEED, (64, 48), fps=30.0)
    assert written.stamps_ns[1] - written.stamps_ns[0] == round(1e9 / 30)
