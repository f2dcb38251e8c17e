"""A usage error is its one sentence and where the usage is, not the dozen lines of usage before it."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from testkit.job_support import ROOT, clip_folder, run_cli, small_checkpoints


def test_a_mistyped_flag_is_one_sentence_that_points_to_help(tmp_path):
    run = run_cli("drive.bag", "--out", str(tmp_path / "o"), "--treads", "2")
    assert run.returncode == 2
    assert run.stderr == (
        "run_batch.py: error: unknown flag --treads; did you mean --threads? (see run_batch.py --help)\n"
    )
    assert "usage:" not in run.stderr


def test_a_missing_argument_and_a_bad_value_are_one_sentence_each(tmp_path):
    missing = run_cli("drive.bag")
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1
    assert "--out" in missing.stderr and missing.stderr.endswith("(see run_batch.py --help)\n")
    bad = run_cli("drive.bag", "--out", str(tmp_path / "o"), "--threads", "0")
    assert bad.returncode == 2
    said = "run_batch.py: error: --threads must be at least 1, got 0 (see run_batch.py --help)\n"
    assert bad.stderr == said


def test_a_finished_job_run_again_is_complete_and_other_settings_are_refused_naming_them(tmp_path, shared):
    folder = clip_folder(shared, tmp_path / "frames", 2)
    enet, lanenet = small_checkpoints(shared, tmp_path)
    args = (
        str(folder),
        "--out",
        str(tmp_path / "out"),
        "--quiet",
        "--enet-weights",
        str(enet),
        "--lanenet-weights",
        str(lanenet),
    )
    assert run_cli(*args).returncode == 0
    took = json.loads((tmp_path / "out" / "run.json").read_text())["timing"]["whole_s"]
    again = run_cli(*args[:3], *args[4:])  # the same command (not quiet): it says it is complete
    assert again.returncode == 0, again.stderr
    assert (
        f"was complete already: 2 frames (2 ok), processed in {took:.1f} s; nothing was done" in again.stdout
    )
    other = run_cli(*args, "--fusion-rule", "uniform")
    assert other.returncode == 3
    said = other.stderr.strip()
    assert f"{tmp_path / 'out'} holds a finished job of other inputs or settings" in said
    assert "--fusion-rule changed ('solidity' then, 'uniform' now)" in said and "choose a new --out" in said
    assert "cannot resume" not in said and len(said.splitlines()) == 1


def test_fleet_on_a_folder_of_images_says_it_is_one_drive(tmp_path):
    from job.fleet_drives import FleetDrivesError, find_drives

    (tmp_path / "1.jpg").write_bytes(b"\xff\xd8\xff")
    one = "is one drive \\(a folder of images\\), not a folder of drives"
    with pytest.raises(FleetDrivesError, match=one):
        find_drives(tmp_path)
    (tmp_path / "1.jpg").unlink()
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(FleetDrivesError, match="holds no drive"):
        find_drives(tmp_path)


def test_a_folder_of_drives_given_as_one_input_is_pointed_to_fleet(tmp_path):
    for name in ("monday", "tuesday"):
        (tmp_path / "drives" / name).mkdir(parents=True)
        (tmp_path / "drives" / name / "1.jpg").write_bytes(b"\xff\xd8\xff")
    run = run_cli(str(tmp_path / "drives"), "--out", str(tmp_path / "out"))
    assert run.returncode == 3
    assert run.stderr.count("\n") == 1  # one message
    hint = f"It is a folder of 2 drives (monday, tuesday): --fleet {tmp_path / 'drives'} processes each"
    assert hint in run.stderr


def test_the_demo_on_a_folder_in_use_is_refused_before_the_demo_drive_is_made(tmp_path):
    from job.lock import FolderLock

    out, cache = tmp_path / "out", tmp_path / "cache"
    out.mkdir()
    with FolderLock(out):  # a job of this folder running in another process (this one)
        run = subprocess.run(
            [sys.executable, "run_batch.py", "--out", str(out), "--resume"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
            env={**os.environ, "ROADCONF_CACHE": str(cache)},
        )
    assert run.returncode == 3
    assert f"is in use by process {os.getpid()}" in run.stderr and "demo drive" not in run.stderr
    assert not list(cache.glob("**/*.bag"))  # refused before making the demo drive
