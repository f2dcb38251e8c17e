"""Kill the job with SIGKILL at several moments, resume it, and get an uninterrupted run's outputs.

The drive is a ROS1 bag of real TuSimple frames on two topics (raw and JPEG) with one broken message,
run in units of 2 frames with the real checkpoints at a small input size (so that the test takes
seconds). Moments: as soon as the first unit is recorded (the test watches progress.json and kills);
in the middle of a later unit, after a first resume; as the MCAP merge is half done, with frames.parquet
already in place; and after the job is marked complete but before its parts are removed (the job kills
itself on the Nth call of a function, for moments too short to hit from outside). After every resume,
every row and every message equals the uninterrupted run's (the wall-clock timings aside).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fusion.config import FusionConfig
from inference.config import InferenceConfig
from ingest.config import IngestConfig
from job import JobConfig, JobError, run_job
from testkit.bagmaker import (
    ImageStream,
    RawRecord,
    default_stamps,
    image_message,
    serialize,
    tusimple_clip,
    write_ros1_bag,
)
from testkit.job_support import (
    ROOT,
    assert_same_outputs,
    job_outputs,
    landed_units,
    on_call_driver,
    run_cli,
    small_checkpoints,
)

RAW, JPEG = "/front/image_raw", "/front/image/compressed"
UNIT_FRAMES = 2
LANENET = "lanenet_tusimple.pth"
UNITS = 6  # 7 raw messages in 4 units, 3 JPEG ones in 2


@pytest.fixture(scope="module")
def weights(shared, tmp_path_factory) -> tuple[Path, Path]:
    return small_checkpoints(shared, tmp_path_factory.mktemp("weights"), size=(256, 128))


@pytest.fixture(scope="module")
def drive_bag(shared, tmp_path_factory) -> Path:
    frames = tusimple_clip(shared, size=(640, 360))
    stamps = default_stamps(6)
    raw = ImageStream(RAW, frames[:6], "bgr8", stamps_ns=stamps)
    jpeg = ImageStream(JPEG, frames[10:13], "jpeg", stamps_ns=[s + 33_000_000 for s in stamps[:3]])
    short = image_message(frames[0], "bgr8", stamps[3] + 10_000_000, ros1=True)
    short.data = np.zeros(100, np.uint8)  # data shorter than height x step: an error row
    image = "sensor_msgs/msg/Image"
    extra = [RawRecord(RAW, image, serialize(short, image, ros1=True), stamps[3] + 14_000_000)]
    return write_ros1_bag(tmp_path_factory.mktemp("bag") / "drive.bag", [raw, jpeg], extra=extra)


@pytest.fixture(scope="module")
def job_args(drive_bag, weights) -> Callable[[Path], list[str]]:
    """The command line of the job, writing into ``out``; ``--quiet`` last."""
    enet, lanenet = weights

    def args(out: Path) -> list[str]:
        return [
            str(drive_bag),
            "--out",
            str(out),
            "--enet-weights",
            str(enet),
            "--lanenet-weights",
            str(lanenet),
            "--unit-frames",
            str(UNIT_FRAMES),
            "--threads",
            "1",
            "--quiet",
        ]

    return args


@pytest.fixture(scope="module")
def reference(job_args, tmp_path_factory):
    out = tmp_path_factory.mktemp("reference") / "out"
    run = run_cli(*job_args(out))
    assert run.returncode == 0, run.stderr
    return out, job_outputs(out)


def _units_done(out: Path) -> int:
    return landed_units(out)


def _partials(out: Path) -> list[str]:
    parts = out / ".parts"
    return sorted(p.name for p in parts.glob("*.partial")) if parts.is_dir() else []


def _start(args: list[str], driver: str | None = None) -> subprocess.Popen:
    command = [sys.executable, "-c", driver] if driver else [sys.executable, str(ROOT / "run_batch.py")]
    return subprocess.Popen([*command, *args], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _kill_when(proc: subprocess.Popen, ready: Callable[[], bool], delay_s: float = 0.0) -> None:
    """SIGKILL ``proc`` as soon as ``ready()`` holds (polled every few ms), after ``delay_s``."""
    deadline = time.monotonic() + 240
    while not ready():
        assert proc.poll() is None, f"the job ended before the moment to kill it: {proc.communicate()}"
        assert time.monotonic() < deadline, "the moment to kill the job never came"
        time.sleep(0.003)
    time.sleep(delay_s)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL


def _killer(target: str, n: int) -> str:
    """A driver that dies on call ``n`` of ``target`` ("package.module:Class.method" or "...:function")."""
    return on_call_driver(target, n, "os.kill(os.getpid(), signal.SIGKILL)")


def _run_to_its_own_kill(args: list[str], driver: str) -> None:
    proc = _start(args, driver)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == -signal.SIGKILL, err.decode()


def _assert_finished_like(out: Path, reference) -> dict:
    ref_dir, ref_outputs = reference
    assert_same_outputs(job_outputs(out), ref_outputs)
    assert not (out / ".parts").exists()
    assert not list(out.glob("*.partial")) and not list(out.glob(".*.tmp"))
    progress = json.loads((out / "progress.json").read_text())
    assert progress["complete"] is True
    info = json.loads((out / "run.json").read_text())
    want = json.loads((ref_dir / "run.json").read_text())
    assert info["frames"] == want["frames"]
    assert (out / "report.html").is_file()
    # the report's figures and sample frames too, byte for byte (its timing plot shows wall-clock times)
    figures = sorted(p.name for p in ref_dir.glob("report_*") if p.name != "report_timing.png")
    assert len(figures) > 2
    for name in figures:
        assert (out / name).read_bytes() == (ref_dir / name).read_bytes(), name
    return info


def test_the_reference_run_accounts_for_every_message(reference):
    out, outputs = reference
    topics = [(r["topic"], r["frame_index"], r["status"]) for r in outputs.rows]
    assert len(topics) == 10  # 6 + 1 raw messages, 3 JPEG ones
    want = [(RAW, i) for i in range(7)] + [(JPEG, i) for i in range(3)]
    assert sorted(t[:2] for t in topics) == sorted(want)
    assert [t[2] for t in topics].count("bad_size") == 1
    times = [m[1] for m in outputs.messages]
    assert times == sorted(times)  # the MCAP is in log-time order
    info = json.loads((out / "run.json").read_text())
    assert info["frames"]["by_status"] == {"ok": 9, "bad_size": 1}
    assert info["units"] == {"total": UNITS, "unit_frames": UNIT_FRAMES}


def test_killed_after_a_unit_and_mid_unit_then_resumed(job_args, reference, tmp_path):
    out = tmp_path / "out"
    args = job_args(out)
    _kill_when(_start(args), lambda: _units_done(out) >= 1)
    assert not (out / "frames.parquet").exists() and not (out / "run.json").exists()
    first = _units_done(out)
    assert 1 <= first < UNITS

    # this session dies as it hands over the first frame of its second unit
    _run_to_its_own_kill([*args, "--resume"], _killer("reports.outputs:DriveOutputs.write", 3))
    second = _units_done(out)
    assert second == min(first + 1, UNITS - 1)
    assert _partials(out)  # the unit in flight left its unfinished files...
    assert not (out / "frames.parquet").exists()

    run = run_cli(*args[:-1], "--resume")  # not quiet: it says what it reused
    assert run.returncode == 0, run.stderr
    assert f"{second} of {UNITS} units of work from before" in run.stdout
    info = _assert_finished_like(out, reference)  # ...which are gone, and the unit was done again
    sessions = info["sessions"]
    assert [s["units_at_start"] for s in sessions] == [0, first, second]
    assert [s["outcome"] for s in sessions] == [None, None, "complete"]  # two were killed


def test_killed_saving_progress_during_the_merge_and_while_removing_the_parts(job_args, reference, tmp_path):
    out = tmp_path / "out"
    args = job_args(out)
    # as progress.json is about to be replaced after the second unit, its new version written aside
    # (renames: progress.json at the start, then per unit its two parts, its record and progress.json)
    _run_to_its_own_kill(args, _killer("reports.durable:replace_durably", 9))
    assert _units_done(out) == 1 and list(out.glob(".progress.json.*.tmp"))
    assert len(list((out / ".parts").glob("*.mcap"))) == 2  # the second unit landed, but is not listed

    # as the merge, which takes the units in as they land, opens the last unit's MCAP part: every unit
    # is done, both outputs are half written
    _run_to_its_own_kill([*args, "--resume"], _killer("job.merge:make_reader", UNITS))
    assert _units_done(out) == UNITS
    assert (out / "frames.parquet.partial").is_file() and not (out / "frames.parquet").exists()
    assert (out / "annotated.mcap.partial").is_file() and not (out / "annotated.mcap").exists()
    assert not (out / "run.json").exists()  # nothing says the job finished

    _run_to_its_own_kill([*args, "--resume"], _killer("job.drive_job:remove_parts", 1))
    assert json.loads((out / "progress.json").read_text())["complete"] is True
    assert (out / ".parts").is_dir()
    finished = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}

    run = run_cli(*args[:-1], "--resume")
    assert run.returncode == 0, run.stderr
    assert "was complete already" in run.stdout
    _assert_finished_like(out, reference)
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == finished  # left as it was


def test_without_resume_an_unfinished_job_is_refused_and_a_changed_job_cannot_resume(
    job_args, drive_bag, weights, shared, reference, tmp_path
):
    out = tmp_path / "out"
    term = _start(job_args(out)[:-1])  # SIGTERM (systemd, timeout): stops as Ctrl-C does, and says so
    while _units_done(out) < 1:
        assert term.poll() is None, term.communicate()
        time.sleep(0.003)
    term.send_signal(signal.SIGTERM)
    _, err = term.communicate(timeout=60)
    assert term.returncode == 130
    assert f"interrupted; what is done is kept in {out}: rerun with --resume" in err.decode()
    assert json.loads((out / "progress.json").read_text())["sessions"][0]["outcome"] == "interrupted"
    enet, lanenet = weights
    config = JobConfig(
        inputs=(drive_bag,),
        out_dir=out,
        inference=InferenceConfig(enet_weights=enet, lanenet_weights=lanenet, device="cpu", threads=1),
        unit_frames=UNIT_FRAMES,
        progress="quiet",
    )
    with pytest.raises(JobError, match="is not empty: it holds a job already; rerun with --resume"):
        run_job(config)
    with pytest.raises(JobError, match=r"setting fusion\.rule changed \('solidity' then, 'uniform' now\)"):
        run_job(replace(config, fusion=FusionConfig(rule="uniform")), resume=True)
    with pytest.raises(JobError, match=r"the device the networks run on changed \(threads: 1 then, 2 now\)"):
        run_job(replace(config, inference=replace(config.inference, threads=2)), resume=True)
    moved = tmp_path / "moved_enet.pth"
    moved.write_bytes(enet.read_bytes())  # the same checkpoint elsewhere is the same job...
    other = replace(config.inference, enet_weights=moved, lanenet_weights=shared / "models" / LANENET)
    with pytest.raises(JobError, match="the lanenet checkpoint is another file"):  # ...another is not
        run_job(replace(config, inference=other), resume=True)
    before = drive_bag.stat()
    os.utime(drive_bag, ns=(time.time_ns(), time.time_ns()))  # the input was touched since
    try:
        with pytest.raises(JobError, match=f"the input {drive_bag} changed"):
            run_job(config, resume=True)
    finally:
        os.utime(drive_bag, ns=(before.st_atime_ns, before.st_mtime_ns))
    with pytest.raises(JobError, match="cannot resume") as err:
        run_job(replace(config, ingest=IngestConfig(every=2)), resume=True)
    assert "\n" not in str(err.value)
    listed = _units_done(out)
    damaged = out / ".parts" / "00000.mcap"
    damaged.write_bytes(damaged.read_bytes()[:-100])  # a landed part that no longer checks out
    result = run_job(replace(config, inference=replace(config.inference, enet_weights=moved)), resume=True)
    assert result.units_reused == listed - 1 and result.total == 10  # it was done again
    assert_same_outputs(job_outputs(out), reference[1])


def test_the_merge_keeps_up_with_the_units_and_takes_them_in_any_order(
    drive_bag, weights, reference, tmp_path, monkeypatch
):
    import job.drive_job as drive_job
    from ingest import open_drive
    from job.finish import merge_outputs
    from job.side_messages import SideMessages

    enet, lanenet = weights
    config = JobConfig(
        inputs=(drive_bag,),
        out_dir=tmp_path / "job",
        unit_frames=UNIT_FRAMES,
        progress="quiet",
        inference=InferenceConfig(enet_weights=enet, lanenet_weights=lanenet, threads=1),
    )
    written: list[tuple[int, int]] = []  # (rows landed, rows merged) after each unit
    land, finish = drive_job.DriveJob.land, drive_job.DriveJob.finish

    def measured_land(self, done):
        land(self, done)
        written.append((self.manifest.rows(), self.merge.merge.rows_written))

    def stop_before_the_finish(self, *args, **kwargs):
        raise KeyboardInterrupt  # every part landed and kept, as after a kill

    monkeypatch.setattr(drive_job.DriveJob, "land", measured_land)
    monkeypatch.setattr(drive_job.DriveJob, "finish", stop_before_the_finish)
    with pytest.raises(KeyboardInterrupt):
        run_job(config)
    assert len(written) == UNITS
    total = len(reference[1].rows)
    for landed, merged in written[:-1]:
        # what is not merged yet is at most a unit of each of the two topics: the merge keeps up
        assert merged <= landed and landed - merged <= 2 * UNIT_FRAMES, written
    assert total - written[-2][1] <= 2 * UNIT_FRAMES  # what the last unit left to merge

    # the same parts taken in backwards give the same outputs: a row waits for every part before it
    monkeypatch.setattr(drive_job.DriveJob, "finish", finish)
    parts = sorted((out := config.out_dir / ".parts").glob("*.json"))
    from job.manifest import UnitDone
    from job.merge import Part
    from job.workdir import part_paths

    landed = [UnitDone.load(p) for p in parts]
    backwards = [Part(d, *part_paths(config.out_dir, d.number)) for d in reversed(landed)]
    drive = open_drive(list(config.inputs), config.ingest)
    try:
        merged = tmp_path / "backwards"
        merged.mkdir()
        merge_outputs(merged, backwards, config, drive.topics, SideMessages.from_drive(drive))
    finally:
        drive.close()
    assert out.is_dir()
    assert_same_outputs(job_outputs(merged), reference[1])
