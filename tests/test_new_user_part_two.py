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

from testkit.job_support import (
    ROOT,
    assert_same_outputs,
    clip_folder,
    job_outputs,
    landed_units,
    on_call_driver,
    roadconf,
    run_cli,
    small_checkpoints,
)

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


def test_a_resume_accepts_settings_that_change_no_output(shared, tmp_path):
    enet, lanenet = small_checkpoints(shared, tmp_path, size=(128, 64))
    frames = clip_folder(shared, tmp_path / "clip", 6)
    common = [str(frames), "--quiet", "--enet-weights", str(enet), "--lanenet-weights", str(lanenet)]
    whole = tmp_path / "whole"
    assert run_cli(*common, "--out", whole, "--unit-frames", "2").returncode == 0
    out = tmp_path / "out"
    args = [*common, "--out", str(out), "--unit-frames", "2"]
    driver = on_call_driver("reports.outputs:DriveOutputs.write", 4, "os.kill(os.getpid(), signal.SIGKILL)")
    killed = subprocess.run([sys.executable, "-c", driver, *args], cwd=ROOT, capture_output=True, timeout=300)
    assert killed.returncode == -9 and landed_units(out) >= 1
    loud = [a for a in common if a != "--quiet"]  # notes are said unless --quiet
    resumed = run_cli(*loud, "--out", out, "--unit-frames", "3", "--batch-size", "2", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert (
        "--unit-frames 3 given; the job in" in resumed.stderr
        and "keeps the units of 2 frames" in resumed.stderr
    )
    assert_same_outputs(job_outputs(out), job_outputs(whole))


def test_a_finished_fleet_run_again_is_complete_with_its_own_time(shared, tmp_path):
    enet, lanenet = small_checkpoints(shared, tmp_path, size=(128, 64))
    drives = tmp_path / "drives"
    for name in ("a", "b"):
        clip_folder(shared, drives / name, 2)
    args = ["--fleet", drives, "--out", tmp_path / "fleet", "--workers", "1", "--enet-weights", enet]
    args += ["--lanenet-weights", lanenet]
    first = run_cli(*args)
    assert first.returncode == 0, first.stderr
    record = (tmp_path / "fleet" / "fleet.json").read_bytes()
    again = run_cli(*args)  # the same command, no --resume: it is complete
    assert again.returncode == 0, again.stderr
    took = json.loads(record)["wall_s"]
    assert f"was complete already: 2 of 2 drives, 4 frames, processed in {took:.1f} s" in again.stdout
    assert (tmp_path / "fleet" / "fleet.html").resolve().as_uri() in again.stdout
    assert (tmp_path / "fleet" / "fleet.json").read_bytes() == record  # its record stays as it was
    # the small checkpoints are no demo ones: no warning; a drive's warning is named in the summary
    assert "warning: drive" not in again.stdout
    demo = run_cli("--fleet", drives, "--out", tmp_path / "demo_fleet", "--workers", "1")
    assert demo.returncode == 0, demo.stderr
    assert "warning: drive a: the ENet and LaneNet demo checkpoint(s)" in demo.stdout


def test_every_algorithm_is_drawn_in_a_visible_colour_and_shares_stop_at_100():
    from fusion.registry import PALETTE, describe
    from reports.plots import share_axis_top

    class Plugged:
        def __init__(self, name: str) -> None:
            self.name, self.needs = name, ("image",)

    colours = {describe(Plugged(f"plug{i}")).color for i in range(40)}
    assert colours <= set(PALETTE) and len(colours) > 1
    for r, g, b, _ in colours:  # neither white nor grey: seen on the white plots and on a frame alike
        assert max(r, g, b) - min(r, g, b) > 0.3
    assert share_axis_top([100.0, 0, 0, 0, 0]) == 100.0 and share_axis_top([40.0, 10.0]) == 50.0


def _block(text: str, after: str, language: str) -> str:
    start = text.index(f"```{language}\n", text.index(after)) + len(language) + 4
    return text[start : text.index("```", start)]


def test_the_documented_plug_in_installs_and_runs_as_documented(shared, tmp_path):
    docs = (ROOT / "docs" / "algorithms.md").read_text()
    package = tmp_path / "my_detector"
    package.mkdir()
    (package / "my_detector.py").write_text(_block(docs, "A complete plug-in:", "python"))
    (package / "pyproject.toml").write_text(_block(docs, "A complete plug-in:", "toml"))
    site = tmp_path / "site"
    pip = [
        sys.executable,
        "-m",
        "pip",
        "install",
        "-q",
        "--no-build-isolation",
        "--no-deps",
        "--target",
        str(site),
    ]
    done = subprocess.run([*pip, str(package)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    enet, lanenet = small_checkpoints(shared, tmp_path, size=(128, 64))
    frames = clip_folder(shared, tmp_path / "clip", 2)
    env = {**os.environ, "PYTHONPATH": str(site)}
    args = [
        sys.executable,
        str(ROOT / "run_batch.py"),
        str(frames),
        "--out",
        str(tmp_path / "out"),
        "--quiet",
    ]
    args += [
        "--enet-weights",
        str(enet),
        "--lanenet-weights",
        str(lanenet),
        "--algorithms",
        "enet,lanenet,lower_half",
    ]
    run = subprocess.run(args, capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
    assert run.returncode == 0, run.stderr
    info = json.loads((tmp_path / "out" / "run.json").read_text())
    assert [a["name"] for a in info["algorithms"]] == ["enet", "lanenet", "lower_half"]
    assert info["algorithms"][2]["version"] == "my-detector 0.1.0"


def test_messages_point_the_right_way(shared, tmp_path):
    enet, lanenet = small_checkpoints(shared, tmp_path, size=(128, 64))
    frames = clip_folder(shared, tmp_path / "clip", 2)
    weights = ["--enet-weights", str(enet), "--lanenet-weights", str(lanenet)]
    job = tmp_path / "job"
    assert run_cli(frames, "--out", job, "--quiet", *weights).returncode == 0

    def said(done: subprocess.CompletedProcess, status: int) -> str:
        assert done.returncode == status and "Traceback" not in done.stderr, done.stderr
        assert len(done.stderr.strip().splitlines()) == 1, done.stderr
        return done.stderr

    # a network's flag in a re-run: it does not act there (not "unknown")
    text = said(roadconf("rerun", job, "--out", tmp_path / "r", "--enet-weights", enet), 2)
    assert "--enet-weights does not act in a fusion re-run" in text
    # a re-run of a job not finished
    (tmp_path / "unfinished").mkdir()
    (tmp_path / "unfinished" / "progress.json").write_text("{}")
    text = said(roadconf("rerun", tmp_path / "unfinished", "--out", tmp_path / "r2"), 3)
    assert "its job is not finished; finish it first" in text
    # a text file as a checkpoint, ENet's weights given as LaneNet's, a misspelt path, a misspelt rule
    notes = tmp_path / "notes.txt"
    notes.write_text("hello\n")
    text = said(
        run_cli(frames, "--out", tmp_path / "a", "--enet-weights", notes, "--lanenet-weights", lanenet), 3
    )
    assert "is not a PyTorch file" in text and "(given as --enet-weights)" in text
    text = said(
        run_cli(frames, "--out", tmp_path / "b", "--enet-weights", enet, "--lanenet-weights", enet), 3
    )
    assert "LaneNet weights were expected here (given as --lanenet-weights)" in text
    misspelt = enet.with_name(enet.stem[:-1] + enet.suffix)
    text = said(
        run_cli(frames, "--out", tmp_path / "c", "--enet-weights", misspelt, "--lanenet-weights", lanenet), 3
    )
    assert f"does not exist; did you mean {enet}?" in text
    text = said(run_cli(frames, "--out", tmp_path / "d", "--fusion-rule", "solid", *weights), 2)
    assert "did you mean solidity?" in text


def test_a_synthetic_drive_is_no_real_drive_and_the_figures_add_up(shared, tmp_path):
    bag = tmp_path / "coast.bag"
    assert roadconf("synth", bag, "--frames", "1", "--size", "320x180").returncode == 0
    out = tmp_path / "out"
    run = run_cli(bag, "--out", out)  # the demo checkpoints on roadconf synth's drive
    assert run.returncode == 0, run.stderr
    info = json.loads((out / "run.json").read_text())
    assert (
        not [w for w in info["warnings"] if "demo checkpoint" in w]
        and "ran on a real drive" not in run.stdout
    )
    assert info["timing"]["steady_frames_per_s"] is None  # one frame, all warm-up: no steady rate
    report = (out / "report.html").read_text()
    assert f"finished {info['finished']}." in report  # the report's end is run.json's
    rerun = tmp_path / "rerun"
    done = roadconf("rerun", out.relative_to(tmp_path), "--out", rerun, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    again = json.loads((rerun / "run.json").read_text())
    assert again["fusion_rerun_from"] == str(out.resolve())
    assert f"in {again['timing']['whole_s']:.1f} s" in done.stdout  # the terminal says what run.json says


def test_the_evaluators_progress_in_a_pipe_is_lines_of_their_own():
    import io

    from common.progress_line import ProgressLine

    stream = io.StringIO()
    line = ProgressLine("frames", stream)
    for n in range(1, 11):
        line.show(n, 10)
    line.end()
    lines = stream.getvalue().splitlines()
    assert (
        lines[0] == "frames: 1/10"
        and lines[-1] == "frames: 10/10"
        and all(x.count("frames") == 1 for x in lines)
    )
