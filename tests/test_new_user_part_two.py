"""What a new user tripped over, part two (issue 42): defaults that mislead, a silent minute, figures
that don't add up. Each test failed before its change."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from testkit.job_support import ROOT, clip_folder, run_cli, small_checkpoints

REAL = ("models/enet_cityscapes.pth", "models/lanenet_tusimple.pth")


@pytest.fixture(scope="module")
def highway(shared, tmp_path_factory) -> tuple[Path, list[str]]:
    """Three frames of the real TuSimple clip (a highway of five lanes) and the real checkpoints."""
    root = tmp_path_factory.mktemp("highway")
    frames = clip_folder(shared, root / "clip", 3)
    weights = ["--enet-weights", str(shared / REAL[0]), "--lanenet-weights", str(shared / REAL[1])]
    return frames, weights


def test_no_lane_limit_unless_one_is_given(highway, tmp_path):
    frames, weights = highway
    plain, limited = tmp_path / "plain", tmp_path / "limited"
    assert run_cli(frames, "--out", plain, "--quiet", *weights).returncode == 0
    assert run_cli(frames, "--out", limited, "--quiet", "--max-lanes", "3", *weights).returncode == 0
    lanes = pq.read_table(plain / "frames.parquet", columns=["lanenet_lanes"]).column(0).to_pylist()
    assert max(lanes) > 3  # the highway's lanes, which the paper's limit called a false detection
    flags = pq.read_table(plain / "frames.parquet", columns=["over_lane_limit"]).column(0).to_pylist()
    assert flags == [False] * len(lanes)
    assert json.loads((plain / "run.json").read_text())["settings"]["postproc"]["max_lanes"] is None
    report = (plain / "report.html").read_text()
    assert "lane limit: none given" in report and "over the lane limit" not in report
    flags = pq.read_table(limited / "frames.parquet", columns=["over_lane_limit"]).column(0).to_pylist()
    assert flags == [n > 3 for n in lanes]
    assert (
        "found more than 3 lanes (--max-lanes 3, given for this drive"
        in (limited / "report.html").read_text()
    )


def test_building_a_new_checkpoints_model_is_said_at_once_and_once(shared, tmp_path):
    enet, lanenet = small_checkpoints(shared, tmp_path, size=(128, 64))
    frames = clip_folder(shared, tmp_path / "clip", 2)
    env = {**os.environ, "ROADCONF_CACHE": str(tmp_path / "cache")}  # a cold model cache
    args = [sys.executable, str(ROOT / "run_batch.py"), str(frames), "--enet-weights", str(enet)]
    args += ["--lanenet-weights", str(lanenet)]
    first = subprocess.run(
        [*args, "--out", str(tmp_path / "a")], capture_output=True, text=True, env=env, cwd=ROOT
    )
    assert first.returncode == 0, first.stderr
    lines = first.stderr.splitlines()
    said = [line for line in lines if line.startswith("building the OpenVINO model of")]
    assert len(said) == 2 and "ENet" in said[0] and "LaneNet" in said[1]
    assert all("once per checkpoint, kept in " + str(tmp_path / "cache" / "models") in line for line in said)
    assert lines.index(said[0]) == 0  # before anything else: the first line of a silent minute
    assert sum(line.strip().startswith("built ") and line.endswith(" s") for line in lines) == 2
    again = subprocess.run(
        [*args, "--out", str(tmp_path / "b")], capture_output=True, text=True, env=env, cwd=ROOT
    )
    assert again.returncode == 0 and "building the OpenVINO model" not in again.stderr
