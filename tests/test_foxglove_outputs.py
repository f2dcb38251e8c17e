"""What a reviewer navigates. In Foxglove: the layout written beside the MCAP names topics that are in
it, each frame keeps its own ``header.frame_id``, and the confidence map has annotations in its own
pixels (read back with the Python MCAP reader and Foxglove's TypeScript one). In the report (headless
Chromium): a colour key, thumbnails that open the full-size frame, the lane limit explained, and
sample labels that agree with the flags."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from mcap.reader import make_reader

from ingest.side_topics import calibration_topic
from reports.parquet_reader import scalar_batches
from reports.report_data import choose_samples
from reports.route import read_fixes, route_of
from testkit.bagmaker import (
    ImageStream,
    camera_info_records,
    default_stamps,
    gps_records,
    tusimple_clip,
    write_ros1_bag,
)
from testkit.job_support import clip_folder, run_cli, small_checkpoints
from tests.externals import read_mcap_with_node, run_chromium

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def demo(demo_job) -> Path:
    return demo_job


def _channels(path: Path) -> dict[str, str]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}


def test_the_layout_names_only_topics_of_the_mcap(demo) -> None:
    layout = json.loads((demo / "foxglove_layout.json").read_text(encoding="utf-8"))
    channels = _channels(demo / "annotated.mcap")
    images, annotations, plotted = set(), set(), set()
    for panel_id, config in layout["configById"].items():
        if panel_id.startswith("Image!"):
            images.add(config["imageMode"]["imageTopic"])
            annotations.update(config["imageMode"]["annotations"])
        if panel_id.startswith("Plot!"):
            plotted.update(p["value"].rsplit(".", 1)[0] for p in config["paths"])
    assert images and annotations and plotted
    assert all(channels[t] == "foxglove.CompressedImage" for t in images)
    assert all(channels[t] == "foxglove.ImageAnnotations" for t in annotations)
    assert all(channels[t] == "roadconf.FrameStats" for t in plotted)

    def panels(node) -> set[str]:
        return {node} if isinstance(node, str) else panels(node["first"]) | panels(node["second"])

    assert panels(layout["layout"]) == set(layout["configById"])


def test_frames_keep_their_own_frame_id(demo) -> None:
    table = pq.read_table(demo / "frames.parquet", columns=["topic", "frame_id", "status"]).to_pylist()
    ids = {r["frame_id"] for r in table}
    assert len(ids) == 1 and "" not in ids and ids != {r["topic"].strip("/") for r in table}
    (frame_id,) = ids
    with open(demo / "annotated.mcap", "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if channel.topic.endswith(("/image", "/confidence", "/confidence_temporal")):
                assert CompressedImage.FromString(message.data).frame_id == frame_id
    run = read_mcap_with_node(demo / "annotated.mcap")
    assert run.returncode == 0, run.stderr
    counts = {t: c["indexedCount"] for t, c in json.loads(run.stdout)["channels"].items()}
    ok = sum(r["status"] == "ok" for r in table)
    assert counts[table[0]["topic"] + "/confidence/annotations"] == ok


def test_the_report_keys_its_colours_opens_full_frames_and_explains_the_lane_limit(demo, tmp_path) -> None:
    dom = run_chromium(
        tmp_path / "profile", "--dump-dom", "--virtual-time-budget=3000", (demo / "report.html").as_uri()
    )
    assert dom.returncode == 0
    assert 'class="key"' in dom.stdout and "road confidence C" in dom.stdout
    links = re.findall(r'href="(report_sample_\d+_full\.jpg)"', dom.stdout)
    assert links and all((demo / name).is_file() for name in links)
    full = cv2.imread(str(demo / links[0]))
    assert full.shape[1] == 1280  # the frame's own size, not the thumbnail's
    assert "lane limit: none given (--max-lanes N flags frames with more lanes)" in dom.stdout


def test_typical_samples_are_never_frames_the_flags_single_out() -> None:
    rows = [
        {
            "source": "s",
            "topic": "/t",
            "frame_index": i,
            "stamp_ns": i,
            "log_time_ns": i,
            "width": 8,
            "height": 8,
            "encoding": "bgr8",
            "status": "ok",
            "error": "",
            "frame_id": "",
            "file": "s",
            "source_bytes": None,
            "has_map": i % 3 != 0,
            "over_lane_limit": i % 4 == 0,
            "lanenet_lanes": 4 if i % 4 == 0 else 2,
            "lanenet_lines": 3,
            "enet_regions": 1,
            "confidence_mean": 0.5,
        }
        for i in range(40)
    ]
    choices = choose_samples(pa.Table.from_pylist(rows), total=12, worst=2)
    by_index = {r["frame_index"]: r for r in rows}
    typical = [by_index[c.frame.index] for c in choices if c.reason == "typical"]
    assert len(typical) == 10
    assert all(r["has_map"] and not r["over_lane_limit"] for r in typical)


@pytest.fixture(scope="module")
def drive_with_gps(shared, tmp_path_factory) -> tuple[Path, Path, int]:
    """A ROS1 bag of 10 real TuSimple frames with their camera_info and a GPS fix every 100 ms, processed
    with the real (small) checkpoints."""
    root = tmp_path_factory.mktemp("gps")
    frames = tusimple_clip(shared, (320, 180))[:10]
    topic = "/front/image_raw"
    stream = ImageStream(topic, frames, "jpeg", frame_id="front_optical")
    extra = [
        *camera_info_records(topic, default_stamps(10), (320, 180), ros1=True, frame_id="front_optical"),
        *gps_records(8, ros1=True),
    ]
    bag = write_ros1_bag(root / "drive.bag", stream, extra=extra)
    enet, lanenet = small_checkpoints(shared, root)
    out = root / "out"
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "run_batch.py"),
            str(bag),
            "--out",
            str(out),
            "--quiet",
            "--enet-weights",
            str(enet),
            "--lanenet-weights",
            str(lanenet),
        ],
        check=True,
        cwd=ROOT,
        timeout=600,
    )
    return out, bag, 8


def test_camera_calibration_and_gps_fixes_reach_foxglove(drive_with_gps) -> None:
    out, _, n_fixes = drive_with_gps
    channels = _channels(out / "annotated.mcap")
    assert channels["/front/image_raw/calibration"] == "foxglove.CameraCalibration"
    assert channels["/gps/fix"] == "foxglove.LocationFix"
    image_ids, calibrations, fixes = set(), [], []
    with open(out / "annotated.mcap", "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if channel.topic == "/front/image_raw/image":
                image_ids.add(CompressedImage.FromString(message.data).frame_id)
            elif channel.topic.endswith("/calibration"):
                calibrations.append(CameraCalibration.FromString(message.data))
            elif channel.topic == "/gps/fix":
                fixes.append(LocationFix.FromString(message.data))
    assert image_ids == {"front_optical"}
    assert len(calibrations) == 10 and {c.frame_id for c in calibrations} == image_ids
    assert list(calibrations[0].K) == [800.0, 0, 160.0, 0, 800.0, 90.0, 0, 0, 1]
    assert (calibrations[0].width, calibrations[0].height) == (320, 180)
    assert len(fixes) == n_fixes and fixes[0].latitude == pytest.approx(40.6303)
    node = read_mcap_with_node(out / "annotated.mcap")
    assert node.returncode == 0, node.stderr
    read = json.loads(node.stdout)["channels"]
    assert read["/gps/fix"]["schemaName"] == "foxglove.LocationFix" and read["/gps/fix"]["indexedCount"] == 8
    layout = json.loads((out / "foxglove_layout.json").read_text())
    modes = [c["imageMode"] for k, c in layout["configById"].items() if k.startswith("Image!frame")]
    assert modes[0]["calibrationTopic"] == "/front/image_raw/calibration"
    assert any(k.startswith("map!") for k in layout["configById"])


def test_the_report_draws_the_route_by_confidence(drive_with_gps, tmp_path) -> None:
    out, _, _ = drive_with_gps
    assert (out / "report_route.png").is_file()
    route = cv2.imread(str(out / "report_route.png"))
    assert route is not None and route.std() > 10
    dom = run_chromium(
        tmp_path / "profile", "--dump-dom", "--virtual-time-budget=3000", (out / "report.html").as_uri()
    )
    assert 'id="route"' in dom.stdout and 'data-file="report_route.png"' in dom.stdout
    # the frames inside the GPS's time span are placed on it, between its first and last fix
    fixes = read_fixes(out / "annotated.mcap")
    on_route = route_of(
        fixes,
        scalar_batches(out / "frames.parquet", ("stamp_ns", "log_time_ns", "status", "confidence_mean")),
    )
    assert on_route is not None and on_route.latitude.size > 0
    assert fixes[:, 1].min() <= on_route.latitude.min() <= on_route.latitude.max() <= fixes[:, 1].max()


def test_gps_fixes_outside_every_processed_frame_draw_no_route() -> None:
    # two fixes, both before the drive's frames: no frame on the route, no empty axes at 0, 0
    fixes = np.array([[1e9, 40.63, -8.65], [2e9, 40.64, -8.66]])
    batch = pa.RecordBatch.from_pydict(
        {
            "stamp_ns": [5_000_000_000, 6_000_000_000],
            "log_time_ns": [0, 0],
            "status": ["ok", "ok"],
            "confidence_mean": [0.5, 0.6],
        }
    )
    assert route_of(fixes, [batch]) is None
    inside = pa.RecordBatch.from_pydict(
        {"stamp_ns": [1_500_000_000], "log_time_ns": [0], "status": ["ok"], "confidence_mean": [0.5]}
    )
    on_route = route_of(fixes, [inside])
    assert on_route is not None and on_route.latitude.tolist() == pytest.approx([40.635])


def test_a_drive_without_gps_has_no_route_section(demo) -> None:
    html = (demo / "report.html").read_text()
    assert 'id="route"' not in html and not (demo / "report_route.png").exists()


def test_an_image_folder_lands_on_its_own_day_not_in_1970(shared, tmp_path) -> None:
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, frame in enumerate(tusimple_clip(shared, (160, 90))[:3]):
        cv2.imwrite(str(folder / f"{i}.jpg"), frame)
    enet, lanenet = small_checkpoints(shared, tmp_path)
    times = {}
    for name, extra in (("mtime", []), ("given", ["--start-time", "2026-12-17T09:30:00+00:00"])):
        out = tmp_path / name
        subprocess.run(
            [
                sys.executable,
                str(ROOT / "run_batch.py"),
                str(folder),
                "--out",
                str(out),
                "--quiet",
                "--enet-weights",
                str(enet),
                "--lanenet-weights",
                str(lanenet),
                *extra,
            ],
            check=True,
            cwd=ROOT,
            timeout=600,
        )
        node = read_mcap_with_node(out / "annotated.mcap")
        assert node.returncode == 0, node.stderr
        channels = json.loads(node.stdout)["channels"]
        times[name] = sorted(int(m["logTime"]) for m in channels["/images/image"]["messages"])
    first_file = (folder / "0.jpg").stat().st_mtime_ns
    assert times["mtime"] == [first_file + i * 100_000_000 for i in range(3)]  # 10 frames/s by default
    assert times["given"][0] == 1_797_499_800 * 10**9


def _small_job(shared: Path, tmp_path: Path, drive: Path, *extra: str) -> subprocess.CompletedProcess:
    """``run_batch.py DRIVE --out TMP/out EXTRA`` with the real checkpoints cut small, finished."""
    enet, lanenet = small_checkpoints(shared, tmp_path)
    run = run_cli(
        drive,
        "--out",
        tmp_path / "out",
        "--enet-weights",
        enet,
        "--lanenet-weights",
        lanenet,
        *extra,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    return run


def test_calibration_topic_follows_image_transport_names():
    assert calibration_topic("/front/image_raw") == "/front/camera_info"
    assert calibration_topic("/front/image_raw/compressed") == "/front/camera_info"  # image_transport's
    assert calibration_topic("/ns/cam/image_rect/theora") == "/ns/cam/camera_info"
    assert calibration_topic("/compressed") == "/camera_info"  # a topic named so, not a transport


def test_a_bag_of_compressed_images_gets_its_camera_calibration(shared, tmp_path) -> None:
    # the most common recording: /x/image_raw/compressed beside /x/camera_info
    frames = tusimple_clip(shared, (320, 180))[:6]
    topic = "/front/image_raw/compressed"
    stream = ImageStream(topic, frames, "jpeg", frame_id="front_optical")
    info = camera_info_records(
        topic, default_stamps(6), (320, 180), ros1=True, frame_id="front_optical", topic="/front/camera_info"
    )
    bag = write_ros1_bag(tmp_path / "drive.bag", stream, extra=info)
    _small_job(shared, tmp_path, bag, "--quiet")
    out = tmp_path / "out"
    with open(out / "annotated.mcap", "rb") as f:
        found = [
            CameraCalibration.FromString(m.data)
            for _, c, m in make_reader(f).iter_messages()
            if c.topic == topic + "/calibration"
        ]
    assert len(found) == 6 and {c.frame_id for c in found} == {"front_optical"}
    assert (found[0].width, found[0].height) == (320, 180)
    run = json.loads((out / "run.json").read_text())
    assert run["side_topics"]["calibrations"] == {"read": 6, "used": 6, "left_out": {}}


def test_the_mcap_says_which_job_made_it(drive_with_gps) -> None:
    # a Metadata record (what `mcap info` and Foxglove show) of the job, and a profile in the header
    out, bag, _ = drive_with_gps
    run = json.loads((out / "run.json").read_text())
    with open(out / "annotated.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        records = list(reader.iter_metadata())
    assert header.profile == "roadconf"
    (job,) = [m.metadata for m in records if m.name == "roadconf.job"]
    assert job["drive"] == "drive" and json.loads(job["inputs"]) == [str(bag)]
    for name in ("enet", "lanenet"):
        described = run["checkpoints"][name]
        assert job[f"checkpoint.{name}"] == f"{described['path']} sha256:{described['sha256']}"
    assert json.loads(job["settings"]) == run["settings"]
    assert json.loads(job["libraries"])["mcap"] == run["libraries"]["mcap"]


def test_the_sample_frames_heading_and_colour_key_say_what_the_pictures_show(demo, tmp_path) -> None:
    dom = run_chromium(
        tmp_path / "profile", "--dump-dom", "--virtual-time-budget=3000", (demo / "report.html").as_uri()
    ).stdout
    section = dom.split('id="samples"', 1)[1].split("</section>")[0]
    tags = re.findall(r'<span class="tag[^"]*">([^<]+)</span>', section)
    assert tags, "no sample frame"
    if set(tags) == {"typical"}:  # the demo: no frame over the lane limit or without a map
        assert "Sample frames with their overlays: typical ones, spread over the drive" in dom
    else:
        assert "Sample frames with their overlays: the worst first" in dom
    assert "worst first) with" not in dom
    assert "where C is 0, no algorithm says road: the frame is shown as it is" in dom
    assert "black: 0" not in dom


def test_a_one_frame_drive_s_report_has_no_empty_timing_chart(shared, tmp_path) -> None:
    _small_job(shared, tmp_path, clip_folder(shared, tmp_path / "frames", 1), "--quiet")
    out = tmp_path / "out"
    dom = run_chromium(
        tmp_path / "profile", "--dump-dom", "--virtual-time-budget=3000", (out / "report.html").as_uri()
    ).stdout
    timing = dom.split('id="timing"', 1)[1].split("</section>")[0]
    assert "No timings beyond the warm-up batch's" in timing
    assert "<img" not in timing


def test_the_terminal_run_json_and_the_report_give_the_same_times(shared, tmp_path) -> None:
    out = tmp_path / "out"
    said = _small_job(shared, tmp_path, clip_folder(shared, tmp_path / "frames", 8)).stdout
    run = json.loads((out / "run.json").read_text())
    timing = run["timing"]
    assert f"8 frames (8 ok) in {timing['whole_s']:.1f} s" in said
    assert (
        f"start-up {timing['startup_s']:.1f} s, steady {timing['steady_frames_per_s']:.2f} frames/s, "
        f"whole job {run['frames_per_s']:.2f} frames/s"
    ) in said
    assert run["frames_per_s"] == timing["frames_per_s"]
    dom = run_chromium(
        tmp_path / "profile", "--dump-dom", "--virtual-time-budget=3000", (out / "report.html").as_uri()
    ).stdout
    found = re.findall(r'<div class="v">([^<]*)</div><div class="k">([^<]*)</div>', dom)
    cards = {k: v for v, k in found}
    assert cards["steady frames / s"] == f"{timing['steady_frames_per_s']:.2f}"
    assert cards["whole job frames / s"] == f"{run['frames_per_s']:.2f}"
    assert cards["start-up"] == f"{timing['startup_s']:.1f} s"
    assert cards["wall time"] == f"{timing['whole_s']:.1f} s"


def test_the_records_name_the_input_by_its_absolute_path_whatever_was_typed(shared, tmp_path) -> None:
    # a reader of the MCAP or the Parquet elsewhere cannot resolve "../frames" (nor read "/x/work/../frames")
    clip_folder(shared, tmp_path / "frames", 2)
    enet, lanenet = small_checkpoints(shared, tmp_path)
    (tmp_path / "work").mkdir()
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "run_batch.py"),
            "../frames",
            "--out",
            "../out",
            "--quiet",
            "--enet-weights",
            str(enet),
            "--lanenet-weights",
            str(lanenet),
        ],
        cwd=tmp_path / "work",
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    absolute = str(tmp_path / "frames")
    assert set(pq.read_table(tmp_path / "out" / "frames.parquet").column("source").to_pylist()) == {absolute}
    with open(tmp_path / "out" / "annotated.mcap", "rb") as f:
        reader = make_reader(f)
        stats = [json.loads(m.data) for _, c, m in reader.iter_messages() if c.topic.endswith("/stats")]
        (job,) = [m.metadata for m in reader.iter_metadata() if m.name == "roadconf.job"]
    assert len(stats) == 2 and {s["source"] for s in stats} == {absolute}
    assert json.loads(job["inputs"]) == [absolute]
