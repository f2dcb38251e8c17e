"""Exactly one row per image message, a pathological frame bounded and recorded, and the same job
twice giving the same outputs."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader

from common import status
from inference.config import InferenceConfig
from ingest import Drive, Frame, WorkUnit
from ingest.accounting import AccountingError, account_frames
from job import JobConfig, JobError, run_job
from testkit.bagmaker import ImageStream, default_stamps, tusimple_clip, write_ros1_bag
from testkit.job_support import all_lanes_checkpoint, assert_same_outputs, job_outputs, small_checkpoints


def _frame(index: int, topic: str = "/cam") -> Frame:
    return Frame(
        source="bag",
        topic=topic,
        index=index,
        log_time_ns=1000 + index,
        encoding="bgr8",
        width=1,
        height=1,
        image=np.zeros((1, 1, 3), np.uint8),
    )


def test_skipped_messages_become_read_error_rows_in_their_place():
    unit = WorkUnit("bag", "/cam", 4, 12)  # every 2: indices 4, 6, 8, 10
    frames = [_frame(6), _frame(10)]
    out = list(account_frames(frames, unit, 2, lambda i: 1000 + i))
    assert [(f.index, f.status) for f in out] == [
        (4, status.READ_ERROR),
        (6, "ok"),
        (8, status.READ_ERROR),
        (10, "ok"),
    ]
    assert out[0].log_time_ns == 1004 and "was not returned by the reader" in out[0].error


@pytest.mark.parametrize(
    "frames, words",
    [
        ([_frame(4), _frame(4)], "twice or out of order"),
        ([_frame(6), _frame(4)], "twice or out of order"),
        ([_frame(5)], "for the unit /cam [4, 12)"),
        ([_frame(4, "/other")], "message 4 of /other"),
    ],
)
def test_a_frame_twice_or_from_elsewhere_stops_the_job(frames, words):
    with pytest.raises(AccountingError, match=words.replace("[", r"\[").replace(")", r"\)")):
        list(account_frames(frames, WorkUnit("bag", "/cam", 4, 12), 2, lambda i: i))


@pytest.fixture(scope="module")
def small(shared, tmp_path_factory):
    folder = tmp_path_factory.mktemp("small")
    enet, lanenet = small_checkpoints(shared, folder, size=(128, 64))
    clip = tusimple_clip(shared, size=(320, 180))
    stamps = default_stamps(8)
    streams = [
        ImageStream("/cam/a", clip[:8], "bgr8", stamps_ns=stamps),
        ImageStream("/cam/b", clip[8:12], "jpeg", stamps_ns=[s + 5_000_000 for s in stamps[:4]]),
    ]
    bag = write_ros1_bag(folder / "drive.bag", streams)
    config = JobConfig(
        inputs=(bag,),
        out_dir=folder / "out",
        inference=InferenceConfig(enet_weights=enet, lanenet_weights=lanenet, device="cpu", threads=1),
        unit_frames=3,
        progress="quiet",
    )
    return config, folder


def test_a_message_the_reader_drops_is_still_a_row(small, tmp_path, monkeypatch):
    config, _ = small
    real = Drive.frames

    def dropping(self, unit=None):
        return (f for f in real(self, unit) if not (f.topic == "/cam/a" and f.index == 4))

    monkeypatch.setattr(Drive, "frames", dropping)
    result = run_job(replace(config, out_dir=tmp_path / "out"))
    rows = pq.read_table(tmp_path / "out" / "frames.parquet", columns=["topic", "frame_index", "status"])
    rows = rows.to_pylist()
    assert [r["frame_index"] for r in rows if r["topic"] == "/cam/a"] == list(range(8))
    assert [r["status"] for r in rows if r["topic"] == "/cam/a"].count(status.READ_ERROR) == 1
    assert result.status_counts == {"ok": 11, status.READ_ERROR: 1}


def test_a_reader_that_repeats_a_message_stops_the_job_with_one_sentence(small, tmp_path, monkeypatch):
    config, _ = small
    real = Drive.frames

    def repeating(self, unit=None):
        for frame in real(self, unit):
            yield frame
            if frame.index == 1:
                yield frame

    monkeypatch.setattr(Drive, "frames", repeating)
    with pytest.raises(JobError, match="twice or out of order; this is a bug") as err:
        run_job(replace(config, out_dir=tmp_path / "out"))
    assert "\n" not in str(err.value)


def test_the_same_job_twice_gives_the_same_outputs(small, tmp_path):
    config, _ = small
    first, second = replace(config, out_dir=tmp_path / "a"), replace(config, out_dir=tmp_path / "b")
    run_job(first)
    run_job(second)
    assert_same_outputs(job_outputs(second.out_dir), job_outputs(first.out_dir))
    meta = [pq.ParquetFile(c.out_dir / "frames.parquet").metadata for c in (first, second)]
    assert meta[0].metadata == meta[1].metadata and meta[0].created_by == meta[1].created_by  # no clock
    headers = []
    for c in (first, second):
        with open(c.out_dir / "annotated.mcap", "rb") as f:
            reader = make_reader(f)
            headers.append(reader.get_header())
            assert reader.get_summary().statistics.message_count > 0
    assert headers[0] == headers[1]
    for name in ("report_regions.png", "report_lanes.png", "report_sample_01.jpg"):
        assert (first.out_dir / name).read_bytes() == (second.out_dir / name).read_bytes()


def test_a_frame_of_nothing_but_lane_pixels_is_capped_and_recorded(small, shared, tmp_path):
    config, _ = small
    lanes = all_lanes_checkpoint(shared, tmp_path)
    inference = replace(config.inference, lanenet_weights=lanes)
    clip = tusimple_clip(shared)[18:20]  # 1280x720, at LaneNet's full 512x256
    bag = write_ros1_bag(tmp_path / "drive.bag", ImageStream("/cam", clip, "bgr8"))
    job = replace(config, inputs=(bag,), out_dir=tmp_path / "out", inference=inference)
    assert inference.max_cluster_points == 20_000  # the default cap, against 512 x 206 lane pixels
    run_job(job)
    table = pq.read_table(job.out_dir / "frames.parquet").to_pylist()
    assert [r["status"] for r in table] == ["ok", "ok"]
    assert all(r["cluster_capped"] for r in table)
    horizon = round(job.postproc.horizon_fraction * 256)
    for row in table:
        binary = cv2.imdecode(np.frombuffer(row["lanenet_binary_png"], np.uint8), cv2.IMREAD_UNCHANGED)
        instances = cv2.imdecode(np.frombuffer(row["lanenet_instances_png"], np.uint8), cv2.IMREAD_UNCHANGED)
        assert (binary > 0).all()  # every pixel a lane pixel
        assert (instances[horizon:] > 0).all() and not instances[:horizon].any()  # all assigned a mode
    info = json.loads((job.out_dir / "run.json").read_text())
    assert info["cluster_capped"] == 2
    assert Path(job.out_dir / "report.html").is_file()
