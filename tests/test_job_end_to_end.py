"""The whole job on a ROS1 bag written from real frames, with the real checkpoints: one row per image
message, the stored masks equal the original implementations' outputs, the MCAP reads back in the Python
and TypeScript readers, the report renders, and fusion re-runs from the stored masks alone."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import cv2
import duckdb
import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from sklearn.metrics import adjusted_rand_score

from fusion.config import FusionConfig
from inference.config import InferenceConfig
from job import JobConfig, JobError, rerun_fusion, run_job
from postproc.config import PostprocConfig
from reports.parquet_reader import iter_masks
from testkit.bagmaker import ROS1_STORE, ImageStream, RawRecord, load_frame, serialize, write_ros1_bag
from testkit.job_support import assert_same_outputs, job_outputs
from tests.externals import read_mcap_with_node, run_chromium

ROOT = Path(__file__).resolve().parents[1]
CLIP = "clip_0601_1494452927854312215_20"
RAW_TOPIC = "/top_right_camera/image_rect_color"
JPEG_TOPIC = "/front_camera/image/compressed"


def _expected(shared: Path, name: str) -> dict[str, np.ndarray]:
    base = shared / "models" / "expected" / name
    read = lambda suffix: cv2.imread(f"{base}.{suffix}", cv2.IMREAD_UNCHANGED)  # noqa: E731
    return {
        "road": read("enet_1024x512_trainids.png") == 0,
        "binary": read("lanenet_512x256_binary.png"),
        "instances": read("lanenet_512x256_instances.png"),
    }


@pytest.fixture(scope="module")
def drive_bag(shared, tmp_path_factory) -> Path:
    """Topic 1: TuSimple frames 19 and 20 as bgr8, then a message whose data is short. Topic 2: the Aveiro
    frame as its original JPEG bytes, then a broken JPEG. Plus an IMU-like topic that is not an image."""
    clip = [load_frame(shared, f"frames/tusimple/clip_0601_1494452927854312215/{i}.jpg") for i in (19, 20)]
    raw = ImageStream(RAW_TOPIC, clip, "bgr8", stamps_ns=[1_000_000_000, 1_066_666_667])
    aveiro_jpeg = (shared / "frames/aveiro/aveiro_street.jpg").read_bytes()
    compressed = ROS1_STORE.types["sensor_msgs/msg/CompressedImage"]
    header = ROS1_STORE.types["std_msgs/msg/Header"]
    stamp = ROS1_STORE.types["builtin_interfaces/msg/Time"]

    def jpeg(data: bytes, sec: int) -> bytes:
        msg = compressed(
            header=header(seq=0, stamp=stamp(sec=sec, nanosec=0), frame_id="front"),
            format="jpeg",
            data=np.frombuffer(data, np.uint8),
        )
        return serialize(msg, "sensor_msgs/msg/CompressedImage", ros1=True)

    image = ROS1_STORE.types["sensor_msgs/msg/Image"]
    short = image(
        header=header(seq=2, stamp=stamp(sec=1, nanosec=200_000_000), frame_id="cam"),
        height=720,
        width=1280,
        encoding="bgr8",
        is_bigendian=0,
        step=3840,
        data=np.zeros(100, np.uint8),
    )
    extra = [
        RawRecord(
            RAW_TOPIC,
            "sensor_msgs/msg/Image",
            serialize(short, "sensor_msgs/msg/Image", ros1=True),
            1_200_000_000,
        ),
        RawRecord(JPEG_TOPIC, "sensor_msgs/msg/CompressedImage", jpeg(aveiro_jpeg, 1), 1_010_000_000),
        RawRecord(JPEG_TOPIC, "sensor_msgs/msg/CompressedImage", jpeg(aveiro_jpeg[:10], 1), 1_110_000_000),
    ]
    return write_ros1_bag(tmp_path_factory.mktemp("bag") / "drive.bag", raw, compression="lz4", extra=extra)


@pytest.fixture(scope="module")
def job(shared, drive_bag, tmp_path_factory):
    out = tmp_path_factory.mktemp("job") / "out"
    models = shared / "models"
    config = JobConfig(
        inputs=(drive_bag,),
        out_dir=out,
        inference=InferenceConfig(
            enet_weights=models / "enet_cityscapes.pth",
            lanenet_weights=models / "lanenet_tusimple.pth",
            device="cpu",
        ),
        postproc=PostprocConfig(lane_method="paper"),  # the paper's lanes: its figures are checked below
        progress="quiet",
    )
    return run_job(config), config


def test_one_row_per_image_message_in_order(job):
    result, config = job
    table = pq.read_table(config.out_dir / "frames.parquet")
    rows = table.select(["topic", "frame_index", "status", "error", "stamp_ns"]).to_pylist()
    # In record order across topics, indices counted per topic.
    assert [(r["topic"], r["frame_index"]) for r in rows] == [
        (RAW_TOPIC, 0),
        (JPEG_TOPIC, 0),
        (RAW_TOPIC, 1),
        (JPEG_TOPIC, 1),
        (RAW_TOPIC, 2),
    ]
    statuses = [r["status"] for r in rows]
    assert statuses[:3] == ["ok", "ok", "ok"]
    assert statuses[3] == "decode_error" and rows[3]["error"]
    assert statuses[4] == "bad_size" and rows[4]["error"]
    assert rows[0]["stamp_ns"] == 1_000_000_000
    assert result.total == 5 and result.ok == 3
    assert sum(result.status_counts.values()) == 5


def test_stored_masks_match_the_original_implementations(job, shared):
    _, config = job
    stored = {(m.topic, m.index): m for m in iter_masks(config.out_dir / "frames.parquet")}
    for key, name in (((RAW_TOPIC, 1), CLIP), ((JPEG_TOPIC, 0), "aveiro_street")):
        got, want = stored[key], _expected(shared, name)
        assert got.enet_road.shape == (512, 1024)
        assert (got.enet_road == want["road"]).mean() >= 0.995
        assert (got.lanenet_binary == want["binary"]).mean() >= 0.995
        lane = (got.lanenet_instances > 0) | (want["instances"] > 0)
        assert adjusted_rand_score(want["instances"][lane], got.lanenet_instances[lane]) >= 0.99
        assert got.confidence.shape == (256, 512) and got.confidence.max() <= 1.0


def test_counts_after_post_processing_on_the_real_frames(job):
    _, config = job
    rows = duckdb.sql(
        f"select topic, frame_index, enet_regions, lanenet_lines, lanenet_lanes, region_source, has_map "
        f"from '{config.out_dir / 'frames.parquet'}' where status = 'ok' order by topic, frame_index"
    ).fetchall()
    by_key = {(r[0], r[1]): r[2:] for r in rows}
    # The figures for these two frames (from the expected outputs): TuSimple 1 region, 5 lines,
    # 4 lanes; Aveiro 2 regions, 4 lines, 3 lanes.
    assert by_key[(RAW_TOPIC, 1)][:3] == (1, 5, 4)
    assert by_key[(JPEG_TOPIC, 0)][:3] == (2, 4, 3)
    assert by_key[(JPEG_TOPIC, 0)][3] == ["enet", "enet", "lanenet", "lanenet", "lanenet"]
    assert all(r[-1] for r in by_key.values())
    counts = dict(
        duckdb.sql(
            f"select status, count(*) from '{config.out_dir / 'frames.parquet'}' group by 1"
        ).fetchall()
    )
    assert counts["ok"] == 3 and sum(counts.values()) == 5


def test_mcap_has_one_message_per_processed_frame_and_topic(job):
    _, config = job
    with open(config.out_dir / "annotated.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        counts = Counter(ch.topic for _, ch, _ in reader.iter_messages())
    for topic in (RAW_TOPIC, JPEG_TOPIC):
        assert schemas[f"{topic}/image"] == "foxglove.CompressedImage"
        assert schemas[f"{topic}/confidence"] == "foxglove.CompressedImage"
        assert schemas[f"{topic}/annotations"] == "foxglove.ImageAnnotations"
        assert counts[f"{topic}/stats"] == (3 if topic == RAW_TOPIC else 2)  # every row, failed ones too
    assert counts[f"{RAW_TOPIC}/image"] == counts[f"{RAW_TOPIC}/annotations"] == 2
    assert counts[f"{JPEG_TOPIC}/confidence"] == 1


def test_mcap_opens_in_foxglove_typescript_reader(job):
    _, config = job
    run = read_mcap_with_node(config.out_dir / "annotated.mcap")
    assert run.returncode == 0, run.stderr
    channels = json.loads(run.stdout)["channels"]
    assert channels[f"{RAW_TOPIC}/annotations"]["indexedCount"] == 2
    assert channels[f"{JPEG_TOPIC}/image"]["schemaName"] == "foxglove.CompressedImage"


def test_run_json_and_report(job, shared, tmp_path):
    _, config = job
    info = json.loads((config.out_dir / "run.json").read_text())
    assert info["frames"]["total"] == 5 and info["frames"]["ok"] == 3
    assert len(info["checkpoints"]["enet"]["sha256"]) == 64
    assert info["checkpoints"]["enet"]["named_format"] == "torch_semantic_segmentation/enet"
    assert info["checkpoints"]["lanenet"]["named_format"] == "lanenet_pytorch/lanenet"
    assert info["settings"]["inference"]["clustering"] == "fast"
    url = (config.out_dir / "report.html").as_uri()
    dom = run_chromium(tmp_path / "profile", "--dump-dom", "--virtual-time-budget=3000", url)
    assert dom.returncode == 0 and "Drive report" in dom.stdout


def test_fusion_re_runs_from_the_stored_masks_alone(job, tmp_path):
    _, config = job
    out = tmp_path / "uniform"
    uniform = JobConfig(inputs=(), out_dir=out, fusion=FusionConfig(rule="uniform"), progress="quiet")
    result = rerun_fusion(config.out_dir, uniform)
    assert result.total == 5 and result.ok == 3
    old = {(m.topic, m.index): m for m in iter_masks(config.out_dir / "frames.parquet")}
    new = {(m.topic, m.index): m for m in iter_masks(out / "frames.parquet")}
    assert old.keys() == new.keys()
    for key, m in new.items():
        if m.status == "ok":
            assert np.array_equal(m.lanenet_instances, old[key].lanenet_instances)
    weights = duckdb.sql(f"select region_weight from '{out / 'frames.parquet'}' where status='ok'").fetchall()
    assert all(w == 0.5 for (row,) in weights for w in row)  # 1/N with N = 2 algorithms


def test_an_output_directory_in_use_is_refused(job):
    _, config = job
    with pytest.raises(JobError, match="not empty"):
        run_job(config)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "run_batch.py"), *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )


def test_cli_help_and_bad_input_is_one_sentence(tmp_path):
    assert "--enet-weights" in _cli("--help").stdout
    run = _cli(str(tmp_path / "missing.bag"), "--out", str(tmp_path / "out"))
    assert run.returncode == 3
    assert "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1
    assert "missing.bag" in run.stderr
    run = _cli(str(tmp_path / "x.bag"), "--refuse", str(tmp_path), "--out", str(tmp_path / "out"))
    assert run.returncode == 2 and "INPUT" in run.stderr
    run = _cli(str(tmp_path / "x.bag"), "--rerun-fusion", str(tmp_path), "--out", str(tmp_path / "out"))
    assert run.returncode == 2 and "INPUT" in run.stderr and "deprecated" not in run.stderr


def test_the_fusion_re_run_from_the_command_line_and_its_deprecated_spelling(job, tmp_path):
    _, config = job
    source = str(config.out_dir)
    new = _cli("--rerun-fusion", source, "--fusion-rule", "uniform", "--out", str(tmp_path / "a"))
    assert new.returncode == 0, new.stderr
    assert "deprecated" not in new.stderr
    old = _cli("--refuse", source, "--fusion-rule", "uniform", "--out", str(tmp_path / "b"))
    assert old.returncode == 0, old.stderr
    assert "--refuse is deprecated" in old.stderr and "--rerun-fusion FROM_DIR" in old.stderr
    assert_same_outputs(job_outputs(tmp_path / "b"), job_outputs(tmp_path / "a"))


def test_the_finished_job_is_marked_complete_and_leaves_no_parts(job):
    result, config = job
    progress = json.loads((config.out_dir / "progress.json").read_text())
    assert progress["complete"] is True
    assert progress["done"] == [[0, progress["units_total"]]] and result.units == 2  # one unit per topic
    assert progress["units_total"] == 2 and progress["totals"]["rows"] == result.total
    assert not (config.out_dir / ".parts").exists() and not list(config.out_dir.glob("*.partial"))
    info = json.loads((config.out_dir / "run.json").read_text())
    assert [s["outcome"] for s in info["sessions"]] == ["complete"]
