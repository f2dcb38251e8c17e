"""Settings and inputs a hostile or careless user gives must never take the machine down or end a job
in a traceback (issue 37): a batch size far beyond the drive, a drive named like a fleet's outputs,
symlinks in an image folder, a model-cache entry replaced by a file or a link, and a rerun given one
setting of many.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from testkit.job_support import ROOT

TUSIMPLE_FRAMES = "frames/tusimple/clip_0601_1494452927854312215"

PEAK = """
import sys
from pathlib import Path
from inference.config import InferenceConfig
from job import JobConfig
from job.drive_job import run_job
from testkit.peak_memory import peak_rss_kb

folder, out, batch = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
inference = InferenceConfig(batch_size=batch)
run_job(JobConfig(inputs=(folder,), out_dir=out, inference=inference, progress="quiet"))
print(peak_rss_kb())
"""


def _peak_job(folder: Path, out: Path, batch: int) -> int:
    """The peak RSS (KiB) of a job in its own process: the demo checkpoints, at their full input sizes."""
    done = subprocess.run(
        [sys.executable, "-c", PEAK, str(folder), str(out), str(batch)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert done.returncode == 0, done.stderr
    return int(done.stdout.split()[-1])


@pytest.fixture(scope="module")
def four_frames(shared, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("four")
    for i in range(1, 5):
        shutil.copy(shared / TUSIMPLE_FRAMES / f"{i}.jpg", folder / f"{i}.jpg")
    return folder


def test_a_batch_size_beyond_the_drive_costs_only_the_frames_it_holds(four_frames, tmp_path):
    _peak_job(four_frames, tmp_path / "warm", 2)  # builds the demo models' cache, for both below
    small_kb = _peak_job(four_frames, tmp_path / "small", 2)
    big_kb = _peak_job(four_frames, tmp_path / "big", 256)
    # 512 inference requests made up front took 110 MB more than 4 (20 MB is the processes' noise)
    assert big_kb - small_kb < 40 * 1024, (small_kb, big_kb)


@pytest.mark.parametrize("value", ["100000", "257", "0"])
def test_a_batch_size_that_cannot_make_sense_is_one_sentence(four_frames, tmp_path, value):
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "run_batch.py"),
            str(four_frames),
            "--out",
            str(tmp_path / "out"),
            "--batch-size",
            value,
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"run_batch.py: error: --batch-size must be from 1 to 256 (the frames of a batch are all in memory), "
        f"got {value} (see run_batch.py --help)"
    ]
    assert not (tmp_path / "out").exists()


def test_drives_named_like_the_fleets_own_files_get_folders_of_their_own(four_frames, tmp_path):
    drives = tmp_path / "drives"
    drives.mkdir()
    shutil.copytree(four_frames, drives / "drives.parquet")  # a folder of images, named as the table
    shutil.copytree(four_frames, drives / "fleet.html")
    manifest = tmp_path / "manifest.json"
    manifest.write_text(
        json.dumps(
            {
                "drives": [
                    {"name": "fleet.json", "inputs": [str(four_frames)]},
                    {"name": "drives.parquet.partial", "inputs": [str(four_frames)]},
                ]
            }
        )
    )
    for source, names in (
        (drives, ["drive_drives.parquet", "drive_fleet.html"]),
        (manifest, ["drive_fleet.json", "drive_drives.parquet.partial"]),
    ):
        out = tmp_path / f"out_{source.name}"
        done = subprocess.run(
            [
                sys.executable,
                str(ROOT / "run_batch.py"),
                "--fleet",
                str(source),
                "--out",
                str(out),
                "--workers",
                "1",
                "--threads",
                "1",
                "--unit-frames",
                "4",
                "--quiet",
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert done.returncode == 0, done.stderr
        rows = pq.read_table(out / "drives.parquet").to_pylist()
        assert sorted(r["drive"] for r in rows) == sorted(names)
        assert all(r["outcome"] == "complete" and r["frames_ok"] == 4 for r in rows)
        assert (out / "fleet.json").is_file() and (out / "fleet.html").is_file()
        for name in names:
            assert pq.read_table(out / name / "frames.parquet").num_rows == 4


def test_a_rerun_changes_only_the_settings_given(four_frames, tmp_path):
    source, again, same = tmp_path / "source", tmp_path / "paper", tmp_path / "same"

    def run(*args: object) -> None:
        done = subprocess.run(
            [sys.executable, str(ROOT / "run_batch.py"), *map(str, args), "--quiet"],
            capture_output=True,
            text=True,
            cwd=ROOT,
        )
        assert done.returncode == 0, done.stderr

    run(four_frames, "--out", source, "--max-lanes", 5, "--algorithms", "enet,lanenet,classical")
    run("--rerun-fusion", source, "--out", again, "--lane-method", "paper")
    record = json.loads((again / "run.json").read_text())
    settings = record["settings"]
    assert settings["postproc"]["max_lanes"] == 5 and settings["postproc"]["lane_method"] == "paper"
    assert settings["fusion"]["algorithms"] == ["enet", "lanenet", "classical"]
    assert record["rerun"]["settings_given"] == ["postproc.lane_method"]
    changed = {"postproc.lane_method": {"source": "robust", "rerun": "paper"}}
    assert record["rerun"]["settings_changed"] == changed
    assert "postproc.max_lanes" in record["rerun"]["settings_as_source"]
    rows = pq.read_table(again / "frames.parquet").to_pylist()
    assert all(list(dict(r["algorithm_regions"])) == ["enet", "lanenet", "classical"] for r in rows)
    # the source's warnings are kept (its masks came from the demo checkpoints), and what classical saw
    source_warnings = json.loads((source / "run.json").read_text())["warnings"]
    assert all(w in record["warnings"] for w in source_warnings) and source_warnings
    assert any(w.startswith("'classical' read the frames as") for w in record["warnings"])
    # a re-run given nothing makes the source's rows again (its frames are JPEGs: classical saw them too)
    run("--rerun-fusion", source, "--out", same)
    names = pq.read_schema(source / "frames.parquet").names
    timing = [c for c in names if c.startswith("t_") or c == "warm_up"]
    want = pq.read_table(source / "frames.parquet").drop_columns(timing).to_pylist()
    got = pq.read_table(same / "frames.parquet").drop_columns(timing).to_pylist()
    assert got == want
    assert json.loads((same / "run.json").read_text())["rerun"]["settings_changed"] == {}


def test_a_bad_weights_variable_is_named_in_the_sentence(four_frames, tmp_path):
    env = {**os.environ, "ROADCONF_ENET_WEIGHTS": str(tmp_path / "gone.pth")}
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "run_batch.py"),
            str(four_frames),
            "--out",
            str(tmp_path / "out"),
            "--quiet",
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 3
    assert done.stderr.strip().splitlines() == [
        f"run_batch.py: error: checkpoint {tmp_path / 'gone.pth'} does not exist (the checkpoint "
        "$ROADCONF_ENET_WEIGHTS names: correct or unset it)."
    ]


def test_resume_clears_what_a_kill_left_in_a_finished_job_and_fleet(four_frames, tmp_path):
    drives = tmp_path / "drives"
    drives.mkdir()
    shutil.copytree(four_frames, drives / "clip")
    job, fleet = tmp_path / "job", tmp_path / "fleet"
    run = [sys.executable, str(ROOT / "run_batch.py")]
    commands = {
        "job": [*run, str(four_frames), "--out", str(job), "--quiet"],
        "fleet": [
            *run,
            "--fleet",
            str(drives),
            "--out",
            str(fleet),
            "--workers",
            "1",
            "--threads",
            "1",
            "--quiet",
        ],
    }
    for command in commands.values():
        assert subprocess.run(command, cwd=ROOT, capture_output=True, timeout=600).returncode == 0
    left = [
        job / ".report.html.4242.tmp",
        job / ".parts" / "00000.mcap",
        fleet / ".fleet.html.4242.tmp",
        fleet / ".drives.parquet.4242.tmp",
        fleet / "clip" / ".parts" / "00000.mcap",
        fleet / "clip" / ".report.html.4242.tmp",
    ]
    for path in left:  # what a kill -9 during a write, or before the parts were removed, leaves
        path.parent.mkdir(exist_ok=True)
        path.write_bytes(b"partial")
    for command in commands.values():
        done = subprocess.run([*command, "--resume"], cwd=ROOT, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
    assert [p for p in left if p.exists()] == []
    assert not (job / ".parts").exists() and not (fleet / "clip" / ".parts").exists()
