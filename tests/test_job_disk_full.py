"""A disk that fills up mid-run: the job stops with one sentence (exit status 4), keeps what landed,
and once there is room ``--resume`` finishes it with the outputs of a run that never stopped.

For real on a small tmpfs where this process may mount one (root), and everywhere by making one write
at each stage (a part, progress.json, the merge, the report) fail with ``ENOSPC``.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

import run_batch
from inference.config import InferenceConfig
from job import JobConfig, JobStopped, run_job
from testkit.bagmaker import ImageStream, default_stamps, tusimple_clip, write_ros1_bag
from testkit.job_support import (
    assert_same_outputs,
    job_outputs,
    landed_units,
    one_sentence,
    small_checkpoints,
)

UNIT_FRAMES = 3


@pytest.fixture(scope="module")
def drive(shared, tmp_path_factory):
    folder = tmp_path_factory.mktemp("drive")
    enet, lanenet = small_checkpoints(shared, folder, size=(128, 64))
    clip = tusimple_clip(shared, size=(320, 180))[:12]
    stamps = default_stamps(12)
    raw = ImageStream("/cam/image_raw", clip, "bgr8", stamps_ns=stamps)
    jpeg = ImageStream("/cam/compressed", clip[::2], "jpeg", stamps_ns=[s + 20_000_000 for s in stamps[::2]])
    bag = write_ros1_bag(folder / "drive.bag", [raw, jpeg])
    config = JobConfig(
        inputs=(bag,),
        out_dir=folder / "reference",
        inference=InferenceConfig(enet_weights=enet, lanenet_weights=lanenet, device="cpu", threads=1),
        unit_frames=UNIT_FRAMES,
        progress="quiet",
    )
    run_job(config)
    return config, job_outputs(config.out_dir)


def _mount(path: Path, size: str, remount: bool = False) -> bool:
    if os.geteuid() != 0:
        return False
    options = f"remount,size={size}" if remount else f"size={size}"
    command = ["mount", "-o", options, str(path)] if remount else ["mount", "-t", "tmpfs", "-o", options]
    run = subprocess.run([*command, *([] if remount else ["tmpfs", str(path)])], capture_output=True)
    return run.returncode == 0


def test_a_small_file_system_fills_up_then_the_job_resumes(drive, tmp_path, capsys):
    config, reference = drive
    used = sum(p.stat().st_size for p in config.out_dir.iterdir() if p.name.endswith((".parquet", ".mcap")))
    disk = tmp_path / "disk"
    disk.mkdir()
    if not _mount(disk, f"{used // 3 // 1024}k"):
        pytest.skip("cannot mount a small tmpfs here (needs root); the ENOSPC tests below cover it")
    try:
        out = disk / "out"
        argv = [
            *map(str, config.inputs),
            "--out",
            str(out),
            "--unit-frames",
            str(UNIT_FRAMES),
            "--threads",
            "1",
            "--enet-weights",
            str(config.inference.enet_weights),
            "--lanenet-weights",
            str(config.inference.lanenet_weights),
            "--quiet",
        ]
        assert run_batch.main(argv) == run_batch.EXIT_STOPPED
        line = one_sentence(capsys.readouterr().err)
        assert f"the disk holding {out} is full" in line and "rerun with --resume" in line
        assert not list(out.rglob("*.partial")) and not list(out.rglob("*.tmp"))  # the room is given back
        landed = landed_units(out)
        assert 0 < landed < 6  # it stopped mid-run, with what landed kept
        assert run_batch.main([*argv, "--resume"]) == run_batch.EXIT_STOPPED  # still no room: same sentence
        assert f"the disk holding {out} is full" in one_sentence(capsys.readouterr().err)
        assert _mount(disk, "64m", remount=True)
        assert run_batch.main([*argv, "--resume"]) == run_batch.EXIT_OK
        assert_same_outputs(job_outputs(out), reference)
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True, check=False)


def _no_room(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _fail_on_call(monkeypatch, owner, name: str, n: int, error=_no_room) -> None:
    original, calls = getattr(owner, name), [0]

    def failing(*args, **kwargs):
        calls[0] += 1
        if calls[0] == n:
            error()
        return original(*args, **kwargs)

    monkeypatch.setattr(owner, name, failing)


def _where(stage: str):
    import job.finish
    import job.manifest
    import reports.mcap_writer
    import reports.parquet_writer

    return {
        # a unit's MCAP part, in the middle of its second unit (writer thread)
        "part": (reports.mcap_writer.McapAnnotatedWriter, "write_message", 30),
        # progress.json after the third unit landed (at the start, then per unit its record and itself)
        "progress": (job.manifest, "write_bytes_durably", 7),
        # the Parquet merge (it writes the rows as one row group)
        "merge": (reports.parquet_writer.ParquetFramesWriter, "write_table", 1),
        # the report's plots
        "report": (job.finish, "build_report", 1),
    }[stage]


@pytest.mark.parametrize("stage", ["part", "progress", "merge", "report"])
def test_no_space_at_each_stage_stops_then_resumes(drive, tmp_path, monkeypatch, stage):
    config, reference = drive
    out = tmp_path / "out"
    job = replace(config, out_dir=out)
    owner, name, n = _where(stage)
    if stage == "report":
        from reports.errors import ReportsError

        def error():
            raise ReportsError(f"cannot write the report into {out}: No space left on device")

        _fail_on_call(monkeypatch, owner, name, n, error)
    else:
        _fail_on_call(monkeypatch, owner, name, n)
    with pytest.raises(JobStopped) as stopped:
        run_job(job)
    message = str(stopped.value)
    assert message.startswith(f"the disk holding {out} is full (")
    assert message.endswith("--resume to continue")
    assert "\n" not in message
    assert not list(out.rglob("*.partial")) and not list(out.rglob("*.tmp"))
    assert not (out / "run.json").exists()  # nothing says the job finished
    monkeypatch.undo()  # there is room again
    result = run_job(job, resume=True)
    assert result.total == len(reference.rows)
    assert_same_outputs(job_outputs(out), reference)


def test_a_fleet_on_a_full_disk_stops_resumably_and_quietly(drive, tmp_path):
    config, reference = drive
    used = sum(p.stat().st_size for p in config.out_dir.iterdir() if p.name.endswith((".parquet", ".mcap")))
    drives = tmp_path / "fleet.json"  # the reference job's bag, by the same path and name
    drives.write_text(json.dumps({"drives": [{"name": "drive", "inputs": [str(config.inputs[0])]}]}))
    disk = tmp_path / "disk"
    disk.mkdir()
    if not _mount(disk, f"{used // 3 // 1024}k"):
        pytest.skip("cannot mount a small tmpfs here (needs root); a single job's ENOSPC tests cover much")
    try:
        out = disk / "fleet"
        argv = [
            "--fleet",
            str(drives),
            "--out",
            str(out),
            "--unit-frames",
            str(UNIT_FRAMES),
            "--workers",
            "1",
            "--threads",
            "1",
            "--enet-weights",
            str(config.inference.enet_weights),
            "--lanenet-weights",
            str(config.inference.lanenet_weights),
            "--quiet",
        ]
        run = [sys.executable, str(Path(run_batch.__file__))]
        done = subprocess.run([*run, *argv], capture_output=True, text=True, timeout=600)
        assert done.returncode == run_batch.EXIT_STOPPED, done.stderr
        line = one_sentence(done.stderr)  # no Dask traceback of the failed units beside it
        assert "the disk holding" in line and "is full" in line and "--resume" in line
        assert _mount(disk, "64m", remount=True)
        done = subprocess.run([*run, *argv, "--resume"], capture_output=True, text=True, timeout=600)
        assert done.returncode == run_batch.EXIT_OK, done.stderr
        assert_same_outputs(job_outputs(out / "drive"), reference)
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True, check=False)
