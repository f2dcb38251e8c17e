"""The README's main command on a fresh checkout: ``run_batch.py --out DIR`` with no input generates the
synthetic demo drive and processes it with the committed demo checkpoints, and the result must look
right: against the generator's exact truth, ENet finds the road and LaneNet the lane lines."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import cv2
import duckdb
import numpy as np
import pytest

from reports.parquet_reader import iter_masks
from synthetic import drive_scene, render_frame
from synthetic.demo import DEMO_FRAMES, DEMO_SEED, DEMO_SIZE

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def demo_out(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("demo")
    env = {**os.environ, "ROADCONF_CACHE": str(base / "cache")}
    run = subprocess.run(
        [sys.executable, str(ROOT / "run_batch.py"), "--out", str(base / "out")],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=ROOT,
        env=env,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert "demo drive" in run.stderr
    return base / "out"


def test_demo_writes_every_output(demo_out):
    for name in ("frames.parquet", "annotated.mcap", "run.json", "report.html"):
        assert (demo_out / name).is_file(), name
    rows = duckdb.sql(f"select status, count(*) from '{demo_out / 'frames.parquet'}' group by 1").fetchall()
    assert rows == [("ok", DEMO_FRAMES)]


def test_demo_finds_the_road_and_the_lanes(demo_out):
    ious, lines = [], []
    for stored in iter_masks(demo_out / "frames.parquet"):
        truth = render_frame(drive_scene(DEMO_SEED, stored.index), DEMO_SIZE).road_mask
        h, w = stored.enet_road.shape
        truth = cv2.resize(truth.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
        ious.append((stored.enet_road & truth).sum() / max((stored.enet_road | truth).sum(), 1))
        lines.append(len(np.unique(stored.lanenet_instances)) - 1)
    assert len(ious) == DEMO_FRAMES
    assert np.median(ious) >= 0.85, ious
    assert np.mean(np.array(lines) >= 2) >= 0.8, lines  # lane polygons need two lines
    ((has_map, lanes),) = duckdb.sql(
        f"select avg(has_map::int), avg(lanenet_lanes) from '{demo_out / 'frames.parquet'}'"
    ).fetchall()
    assert has_map == 1.0 and lanes >= 1.0


def test_the_readme_command_run_again_finds_its_job_done(demo_out):
    before = {p.name: p.read_bytes() for p in demo_out.iterdir() if p.is_file()}
    env = {**os.environ, "ROADCONF_CACHE": str(demo_out.parent / "cache")}
    run = subprocess.run(
        [sys.executable, str(ROOT / "run_batch.py"), "--out", str(demo_out)],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=ROOT,
        env=env,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert "is complete already; nothing was done" in run.stdout + run.stderr
    assert {p.name: p.read_bytes() for p in demo_out.iterdir() if p.is_file()} == before
