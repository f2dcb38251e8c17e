"""Bad input to the whole job: a whole-input problem is one sentence and exit status 3 (never a
traceback); a bad message is a row with its error (never a crash or a skipped row); a hostile topic
or frame id never makes the job write outside ``--out``.

The command line runs in this process (``run_batch.main``) except for one case run as a real process;
frames go through the real checkpoints at a small input size (``testkit.job_support``).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader

import run_batch
from testkit.bagmaker import (
    ROS1_STORE,
    ImageStream,
    RawRecord,
    compressed_message,
    default_stamps,
    image_message,
    imu_records,
    serialize,
    truncated_copy,
    tusimple_clip,
    write_ros1_bag,
    write_ros2_bag,
)
from testkit.job_support import one_sentence, run_cli, small_checkpoints

IMAGE, COMPRESSED = "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"


@pytest.fixture(scope="module")
def weights(shared, tmp_path_factory) -> tuple[Path, Path]:
    return small_checkpoints(shared, tmp_path_factory.mktemp("weights"), size=(128, 64))


@pytest.fixture(scope="module")
def clip(shared) -> list[np.ndarray]:
    return tusimple_clip(shared, size=(160, 90))


def _main(capsys, *args: object, weights: tuple[Path, Path] | None = None) -> tuple[int, str, str]:
    """``run_batch.py ARGS`` in this process: (exit status, stdout, stderr)."""
    extra = ["--threads", "1"]
    if weights is not None:
        extra += ["--enet-weights", str(weights[0]), "--lanenet-weights", str(weights[1])]
    code = run_batch.main([*map(str, args), *extra])
    out = capsys.readouterr()
    return code, out.out, out.err


def _refused(capsys, *args: object, weights=None) -> str:
    code, _, err = _main(capsys, *args, weights=weights)
    assert code == run_batch.EXIT_CANNOT_RUN, err
    return one_sentence(err)


# -- whole inputs ---------------------------------------------------------------------------------------


def test_inputs_that_are_not_drives(tmp_path, clip, capsys):
    out = tmp_path / "out"
    empty = tmp_path / "empty.bag"
    empty.write_bytes(b"")
    noise = tmp_path / "noise.bag"
    noise.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    folder = tmp_path / "folder"
    folder.mkdir()
    (folder / "notes.txt").write_text("no bag here\n")
    no_meta = write_ros2_bag(tmp_path / "no_meta", ImageStream("/cam", clip[:2]))
    (no_meta / "metadata.yaml").unlink()
    imu = write_ros1_bag(tmp_path / "imu.bag", [], extra=imu_records(5, ros1=True))
    cases = [
        (tmp_path / "missing.bag", "does not exist"),
        (empty, "is an empty file"),
        (folder, "is a folder with no bag, no metadata.yaml and no image files"),
        (no_meta, "has no metadata.yaml"),
        (imu, "has no image topic"),
    ]
    for path, words in cases:
        line = _refused(capsys, path, "--out", out)
        assert str(path) in line and words in line, line
    assert not out.exists()  # refused before anything was written
    run = run_cli(noise, "--out", out)  # one as a real process: what the user sees
    assert run.returncode == 3
    line = one_sentence(run.stderr)
    assert str(noise) in line and "is not a ROS1 bag, ROS2 bag, MCAP file" in line


def test_topics_naming_an_absent_topic(tmp_path, clip, capsys):
    bag = write_ros1_bag(tmp_path / "drive.bag", ImageStream("/cam/image_raw", clip[:2]))
    line = _refused(capsys, bag, "--out", tmp_path / "out", "--topics", "/cam/nothing")
    assert "/cam/nothing is not in" in line and "/cam/image_raw" in line


def test_a_checkpoint_of_another_architecture(tmp_path, clip, shared, capsys):
    bag = write_ros1_bag(tmp_path / "drive.bag", ImageStream("/cam", clip[:2]))
    lanenet = shared / "models" / "lanenet_tusimple.pth"
    code, _, err = _main(capsys, bag, "--out", tmp_path / "out", "--enet-weights", lanenet)
    assert code == run_batch.EXIT_CANNOT_RUN
    line = one_sentence(err)
    assert "holds LaneNet weights, but ENet weights were expected" in line
    assert not (tmp_path / "out").exists()


def test_an_output_directory_that_cannot_be_written(tmp_path, clip, weights, capsys):
    bag = write_ros1_bag(tmp_path / "drive.bag", ImageStream("/cam", clip[:2]))
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    line = _refused(capsys, bag, "--out", a_file / "out", weights=weights)
    assert "cannot write to the output directory" in line and str(a_file / "out") in line
    line = _refused(capsys, bag, "--out", a_file, weights=weights)
    assert "exists and is not a directory" in line
    mount = tmp_path / "read_only"
    mount.mkdir()
    if not _mount(mount, "ro,size=1m"):
        return  # a read-only mount needs root; the path under a file above covers the rest
    try:
        line = _refused(capsys, bag, "--out", mount / "out", weights=weights)
        assert "cannot write to the output directory" in line and "Read-only file system" in line
    finally:
        _umount(mount)


def _mount(path: Path, options: str) -> bool:
    if os.geteuid() != 0:
        return False
    run = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True)
    return run.returncode == 0


def _umount(path: Path) -> None:
    subprocess.run(["umount", str(path)], capture_output=True, check=False)


def test_a_truncated_ros1_bag_is_processed_up_to_the_cut(tmp_path, clip, weights, capsys):
    camera = ImageStream("/cam", clip[:8], "bgr8")
    full = write_ros1_bag(tmp_path / "full.bag", camera, chunk_threshold=60_000)
    cut = truncated_copy(full, tmp_path / "power_cut.bag", full.stat().st_size * 5 // 8)
    out = tmp_path / "out"
    code, stdout, err = _main(capsys, cut, "--out", out, weights=weights)
    assert code == run_batch.EXIT_OK, err
    assert "Traceback" not in err
    warning = next(line for line in err.splitlines() if "recovered" in line)
    recovered = int(warning.split("recovered ")[1].split()[0])
    rows = pq.read_table(out / "frames.parquet").to_pylist()
    assert 0 < len(rows) < 8 and len(rows) == recovered  # the camera is the only topic
    assert all(r["status"] == "ok" for r in rows)
    assert [r["frame_index"] for r in rows] == list(range(len(rows)))
    info = json.loads((out / "run.json").read_text())
    assert any("recovered" in w for w in info["warnings"]) and info["frames"]["total"] == len(rows)
    assert f"{len(rows)} frames" in stdout


# -- bad messages ---------------------------------------------------------------------------------------


def _frame_bag(path: Path, clip: list[np.ndarray]) -> tuple[Path, list[tuple[str, str]]]:
    """Good frames around every kind of bad message: (topic, expected status) per message in order."""
    stamps = default_stamps(9)
    raw, jpeg = "/cam/image_raw", "/cam/image_raw/compressed"
    records, expected = [], []

    def add(topic: str, msgtype: str, msg: object, status: str) -> None:
        t = stamps[len(records)]
        records.append(RawRecord(topic, msgtype, serialize(msg, msgtype, ros1=True), t + 4_000_000))
        expected.append((topic, status))

    add(raw, IMAGE, image_message(clip[0], "bgr8", stamps[0], ros1=True), "ok")
    short = image_message(clip[1], "bgr8", stamps[1], ros1=True)
    short.data = short.data[: short.step * short.height - 1]  # one byte short of height x step
    add(raw, IMAGE, short, "bad_size")
    unknown = image_message(clip[2], "bgr8", stamps[2], ros1=True)
    unknown.encoding = "yuv422_yuy2_10bit"
    add(raw, IMAGE, unknown, "bad_encoding")
    tiny = image_message(np.full((1, 1, 3), 128, np.uint8), "bgr8", stamps[3], ros1=True)
    add(raw, IMAGE, tiny, "ok")  # 1x1: scaled up to the networks' size like any other frame
    add(raw, IMAGE, image_message(clip[4], "bgr8", stamps[4], ros1=True), "ok")
    corrupt = compressed_message(clip[5], "jpeg", stamps[5], ros1=True)
    data = corrupt.data.copy()
    data[200:600] = 0x00  # the entropy-coded data garbled, markers intact
    corrupt.data = data
    add(jpeg, COMPRESSED, corrupt, "decode_error|ok")
    broken = compressed_message(clip[6], "jpeg", stamps[6], ros1=True)
    broken.data = broken.data[: len(broken.data) // 2]  # cut: no end marker
    add(jpeg, COMPRESSED, broken, "decode_error")
    ok, huge = cv2.imencode(".jpg", np.zeros((4400, 7700, 3), np.uint8))  # beyond 8K UHD, ~0.5 MB
    assert ok
    big = ROS1_STORE.types[COMPRESSED](header=corrupt.header, format="jpeg", data=huge.reshape(-1))
    add(jpeg, COMPRESSED, big, "bad_size")
    add(jpeg, COMPRESSED, compressed_message(clip[8], "jpeg", stamps[8], ros1=True), "ok")
    return write_ros1_bag(path, [], extra=records), expected


def test_every_bad_message_is_a_row_with_its_error(tmp_path, clip, weights, capsys):
    bag, expected = _frame_bag(tmp_path / "bad.bag", clip)
    out = tmp_path / "out"
    code, _, err = _main(capsys, bag, "--out", out, "--unit-frames", "2", weights=weights)
    assert code == run_batch.EXIT_OK, err
    rows = pq.read_table(out / "frames.parquet").to_pylist()
    assert [(r["topic"], r["status"]) in _expanded(expected[i]) for i, r in enumerate(rows)] == [True] * 9
    for row in rows:
        assert (row["error"] == "") == (row["status"] == "ok"), row
        assert (row["confidence_png"] is None) == (row["status"] != "ok")
    by_status = {r["status"]: r for r in rows}
    assert "4400" in by_status["bad_size"]["error"] or "step" in by_status["bad_size"]["error"]
    assert "yuv422_yuy2_10bit" in by_status["bad_encoding"]["error"]
    assert [r["width"] for r in rows if r["frame_index"] == 3 and r["topic"] == "/cam/image_raw"] == [1]
    info = json.loads((out / "run.json").read_text())
    assert info["frames"]["total"] == 9 and sum(info["frames"]["by_status"].values()) == 9
    with open(out / "annotated.mcap", "rb") as f:  # every row has its stats message, failed ones too
        messages = make_reader(f).iter_messages()
        stats = [json.loads(m.data) for _, c, m in messages if c.topic.endswith("/stats")]
    assert sorted((s["topic"], s["frame_index"], s["status"]) for s in stats) == sorted(
        (r["topic"], r["frame_index"], r["status"]) for r in rows
    )


def _expanded(item: tuple[str, str]) -> list[tuple[str, str]]:
    topic, statuses = item
    return [(topic, s) for s in statuses.split("|")]


def test_a_job_whose_every_frame_fails_exits_1(tmp_path, clip, weights, capsys):
    stamps = default_stamps(3)
    records = []
    for i, stamp in enumerate(stamps):
        msg = image_message(clip[i], "bgr8", stamp, ros1=True)
        msg.encoding = "no_such_encoding"
        records.append(RawRecord("/cam", IMAGE, serialize(msg, IMAGE, ros1=True), stamp))
    bag = write_ros1_bag(tmp_path / "bad.bag", [], extra=records)
    out = tmp_path / "out"
    code, said, err = _main(capsys, bag, "--out", out, weights=weights)
    assert code == run_batch.EXIT_ALL_FAILED
    assert "all 3 frames failed" in one_sentence(err)
    run = json.loads((out / "run.json").read_text())
    assert run["frames"]["by_status"] == {"bad_encoding": 3}
    # no frame processed, no speed: not on the terminal, not in run.json, not in the report
    assert "frames/s" not in said
    assert run["frames_per_s"] is None and run["timing"]["frames_per_s"] is None
    assert run["timing"]["steady_frames_per_s"] is None
    assert "frames / s</div>" in (page := (out / "report.html").read_text())
    assert re.search(r'<div class="v">[0-9.]+</div><div class="k">steady frames / s', page) is None


# -- hostile names --------------------------------------------------------------------------------------


# the report's plots name the topics: a 3000-character one or a NUL squeezes them (they still render)
@pytest.mark.filterwarnings("ignore:Glyph 0:UserWarning", "ignore:constrained_layout not applied:UserWarning")
def test_hostile_topic_names_and_frame_ids_stay_inside_out(tmp_path, clip, weights, capsys):
    topics = [
        "/../../../../escaped",
        "/" + "x" * 3000,
        "/cam\\..\\..\\windows",
        str(tmp_path / "absolute_topic"),
        "/nul\x00byte",
    ]
    frame_id = "../../" + "f" * 500
    streams = [
        ImageStream(t, clip[i : i + 1], "bgr8", stamps_ns=[default_stamps(5)[i]], frame_id=frame_id)
        for i, t in enumerate(topics)
    ]
    drive = tmp_path / "drive"
    drive.mkdir()
    bag = write_ros1_bag(drive / "hostile.bag", streams)
    before = _tree(tmp_path)
    out = tmp_path / "work" / "out"
    code, _, err = _main(capsys, bag, "--out", out, "--unit-frames", "1", weights=weights)
    assert code == run_batch.EXIT_OK, err
    created = _tree(tmp_path) - before
    assert all(Path(p).is_relative_to(out) or Path(p) == out.parent for p in created), sorted(created)
    names = {p.name for p in out.iterdir()}
    outputs = {"frames.parquet", "annotated.mcap", "run.json", "progress.json", "report.html"}
    outputs.add("foxglove_layout.json")
    assert names <= outputs | {n for n in names if n.startswith("report_")}
    rows = pq.read_table(out / "frames.parquet").to_pylist()
    assert sorted(r["topic"] for r in rows) == sorted(topics)  # the names are kept, as data
    with open(out / "annotated.mcap", "rb") as f:
        channels = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert {t + "/image" for t in topics} <= channels


def _tree(root: Path) -> set[str]:
    return {str(p) for p in root.rglob("*")}
