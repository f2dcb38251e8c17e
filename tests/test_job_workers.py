"""The CPU stages after the networks in worker processes give the very outputs of the in-process ones, and
the job's timings say start-up, steady rate and whole job apart."""

from __future__ import annotations

import json
from dataclasses import replace

import pyarrow.parquet as pq
import pytest

from inference import InferenceConfig
from job import JobConfig, run_job
from testkit.bagmaker import ImageStream, tusimple_clip, write_ros1_bag
from testkit.job_support import assert_same_outputs, job_outputs, small_checkpoints


@pytest.fixture(scope="module")
def drive(shared, tmp_path_factory):
    folder = tmp_path_factory.mktemp("workers")
    enet, lanenet = small_checkpoints(shared, folder, size=(128, 64))
    clip = tusimple_clip(shared, size=(320, 180))
    streams = [ImageStream("/cam/raw", clip[:10], "bayer_rggb8"), ImageStream("/cam/jpeg", clip[10:], "jpeg")]
    bag = write_ros1_bag(folder / "drive.bag", streams)
    inference = InferenceConfig(enet_weights=enet, lanenet_weights=lanenet, device="cpu", batch_size=2)
    config = JobConfig(
        inputs=(bag,),
        out_dir=folder / "inline",
        inference=inference,
        unit_frames=4,
        progress="quiet",
        cpu_workers=0,
    )
    return config, run_job(config)


def test_worker_processes_give_the_same_outputs(drive, tmp_path):
    config, inline = drive
    pooled = replace(config, out_dir=tmp_path / "pooled", cpu_workers=2)
    result = run_job(pooled)
    assert result.status_counts == inline.status_counts == {"ok": 20}
    assert_same_outputs(job_outputs(pooled.out_dir), job_outputs(config.out_dir))
    info = json.loads((pooled.out_dir / "run.json").read_text())
    assert info["settings"]["job"]["cpu_workers"] == 2


def test_the_warm_up_batch_is_flagged_and_timed_apart(drive):
    config, result = drive
    rows = pq.read_table(config.out_dir / "frames.parquet", columns=["topic", "frame_index", "warm_up"])
    warm = [(r["topic"], r["frame_index"]) for r in rows.to_pylist() if r["warm_up"]]
    assert warm == [("/cam/jpeg", 0), ("/cam/jpeg", 1)]  # the first unit's first batch of 2, no other
    timing = json.loads((config.out_dir / "run.json").read_text())["timing"]
    assert timing == result.timing or timing["frames_processed"] == result.timing["frames_processed"]
    assert timing["frames_processed"] == 20 and timing["warmup_frames"] == 2
    assert 0 < timing["startup_s"] < timing["whole_s"] and 0 < timing["steady_s"] < timing["whole_s"]
    parts = timing["startup_s"] + timing["steady_s"] + timing["finish_s"]
    assert parts == pytest.approx(timing["whole_s"], abs=0.01)
    assert timing["steady_frames_per_s"] == pytest.approx(18 / timing["steady_s"], rel=0.01)
    assert timing["frames_per_s"] == pytest.approx(20 / timing["whole_s"], rel=0.01)
    html = (config.out_dir / "report.html").read_text()
    assert "steady frames / s" in html and "warm-up batch" in html and "start-up" in html
