"""A fleet of drives on a Dask cluster of real worker processes: every good drive's outputs are its
single-drive job's, a broken drive gets its row with the reason, and a killed worker or a killed
client costs nothing but time."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import duckdb
import pyarrow.parquet as pq
import pytest

from inference import InferenceConfig
from job import JobConfig, run_job
from job.fleet import FleetConfig, FleetError, run_fleet
from testkit.bagmaker import ImageStream, tusimple_clip, write_ros1_bag, write_ros2_bag
from testkit.job_support import ROOT, assert_same_outputs, job_outputs, landed_units, small_checkpoints
from testkit.peak_memory import peak_rss_kb
from tests.externals import run_chromium

CLIP = "frames/tusimple/clip_0601_1494452927854312215"
GOOD = ("campus", "harbour", "roundabout")


@pytest.fixture(scope="module")
def fleet(shared, tmp_path_factory):
    """Three drives from the real frames (a ROS1 Bayer bag, a ROS2 mcap bag of JPEGs, an image folder)
    and a broken one, with each good drive's single-drive job as the reference."""
    folder = tmp_path_factory.mktemp("fleet")
    enet, lanenet = small_checkpoints(shared, folder, size=(128, 64))
    clip = tusimple_clip(shared, size=(320, 180))
    drives = folder / "drives"
    drives.mkdir()
    write_ros1_bag(drives / "campus.bag", ImageStream("/camera/image_raw", clip[:10], "bayer_rggb8"))
    write_ros2_bag(drives / "harbour", ImageStream("/camera/compressed", clip[10:18], "jpeg"), storage="mcap")
    (drives / "roundabout").mkdir()
    for n in range(24):
        shutil.copy(shared / CLIP / f"{n % 20 + 1}.jpg", drives / "roundabout" / f"{n + 1}.jpg")
    (drives / "broken.bag").write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 64)  # a header, then nothing
    inference = InferenceConfig(enet_weights=enet, lanenet_weights=lanenet, device="cpu", threads=1)
    job = JobConfig(inputs=(), out_dir=folder / "x", inference=inference, unit_frames=2, progress="quiet")
    inputs = {
        "campus": (drives / "campus.bag",),
        "harbour": (drives / "harbour",),
        "roundabout": (drives / "roundabout",),
    }
    references = {}
    for name in GOOD:
        config = replace(job, inputs=inputs[name], out_dir=folder / "single" / name, drive=name)
        run_job(config)
        references[name] = job_outputs(config.out_dir)
    return drives, job, references


def _same_as_single_jobs(out: Path, references) -> None:
    for name, reference in references.items():
        assert_same_outputs(job_outputs(out / name), reference)


def test_a_fleet_on_two_worker_processes_gives_each_drive_its_single_job_outputs(fleet, tmp_path):
    drives, job, references = fleet
    out = tmp_path / "fleet"
    result = run_fleet(FleetConfig(drives=drives, out_dir=out, job=job, workers=2, threads_per_worker=1))
    assert result.cluster["workers"] == 2 and result.cluster["local"]
    _same_as_single_jobs(out, references)
    rows = {r["drive"]: r for r in pq.read_table(out / "drives.parquet").to_pylist()}
    assert sorted(rows) == ["broken", *GOOD]
    broken = rows["broken"]
    assert broken["outcome"] == "failed" and broken["frames_total"] is None
    assert "broken.bag" in broken["error"] and "\n" not in broken["error"]
    for name in GOOD:
        row = rows[name]
        assert row["outcome"] == "complete" and row["error"] == ""
        assert row["frames_total"] == row["frames_ok"] == {"campus": 10, "harbour": 8, "roundabout": 24}[name]
        assert sum(row["lanes_histogram"]) == row["frames_ok"] and 0 <= row["share_with_map"] <= 1
        assert row["wall_s"] > 0 and row["frames_per_s"] > 0 and (out / row["report"]).is_file()
    fleet_json = json.loads((out / "fleet.json").read_text())
    assert fleet_json["totals"] == {
        "drives": 4,
        "complete": 3,
        "failed": 1,
        "frames_total": 42,
        "frames_ok": 42,
        "frames_per_s": fleet_json["totals"]["frames_per_s"],
    }
    assert fleet_json["cluster"]["threads_per_worker"] == 1
    # one query over every frame of the fleet, the drive in a column
    per_drive = duckdb.sql(
        f"select drive, count(*) from read_parquet('{out}/*/frames.parquet') group by drive order by drive"
    ).fetchall()
    assert per_drive == [("campus", 10), ("harbour", 8), ("roundabout", 24)]


def test_the_fleet_page_shows_the_drives_worst_first_linked_to_their_reports(fleet, tmp_path):
    drives, job, _ = fleet
    out = tmp_path / "fleet"
    run_fleet(FleetConfig(drives=drives, out_dir=out, job=job, workers=1, threads_per_worker=1))
    page = (out / "fleet.html").as_uri()
    dom = run_chromium(tmp_path / "profile", "--dump-dom", "--virtual-time-budget=2000", page)
    assert dom.returncode == 0
    html = dom.stdout
    assert html.index(">broken<") < min(html.index(f">{name}</a>") for name in GOOD)  # failed first
    for name in GOOD:
        assert f'href="{name}/report.html"' in html


def test_a_worker_killed_mid_fleet_costs_only_its_unit(fleet, tmp_path):
    from distributed import Client, LocalCluster

    drives, job, references = fleet
    out = tmp_path / "fleet"
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        pids = sorted(client.run(os.getpid).values())
        killed = []

        def kill_one_worker_once_a_unit_landed() -> None:
            while not list(out.glob("*/.parts/*.parquet")):
                time.sleep(0.02)
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])

        watcher = threading.Thread(target=kill_one_worker_once_a_unit_landed, daemon=True)
        watcher.start()
        config = FleetConfig(
            drives=drives, out_dir=out, job=job, scheduler=cluster.scheduler_address, threads_per_worker=1
        )
        result = run_fleet(config)
        watcher.join(timeout=5)
        assert killed and killed[0] not in client.run(os.getpid).values()  # it died (and was replaced)
    assert [r["outcome"] for r in result.rows if r["drive"] in GOOD] == ["complete"] * 3
    _same_as_single_jobs(out, references)


def _dask(*args: str, log: Path) -> subprocess.Popen:
    """Dask's own command-line tool, as a user starts a cluster: a process group of its own."""
    dask = Path(sys.executable).parent / "dask"
    with open(log, "ab") as out:
        return subprocess.Popen(
            [str(dask), *args], cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
        )


def _stop(process: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=30)


def test_a_cluster_started_with_dask_s_own_tools_survives_a_killed_worker(fleet, tmp_path):
    # `dask scheduler` and two `dask worker` processes, the fleet through --scheduler (a scheduler
    # file), one worker killed (with its nanny) once a unit has landed: each drive is its single job's,
    # its merge made again on the other worker where it was lost
    drives, job, references = fleet
    address, log, out = tmp_path / "scheduler.json", tmp_path / "dask.log", tmp_path / "fleet"
    scheduler = _dask("scheduler", "--scheduler-file", str(address), "--port", "0", "--no-dashboard", log=log)
    workers: list[subprocess.Popen] = []
    try:
        deadline = time.monotonic() + 60
        while not address.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert address.exists(), log.read_text()
        workers = [
            _dask("worker", "--scheduler-file", str(address), "--nthreads", "1", "--no-dashboard", log=log)
            for _ in range(2)
        ]
        fleet_run = _fleet_cli(drives, out, job, "--scheduler", str(address))
        while not list(out.glob("*/.parts/*.parquet")) and fleet_run.poll() is None:
            time.sleep(0.02)
        _stop(workers[0])
        _, err = fleet_run.communicate(timeout=600)
        assert fleet_run.returncode == 5, err  # the broken drive
        assert "Traceback" not in err
        rows = {r["drive"]: r for r in pq.read_table(out / "drives.parquet").to_pylist()}
        assert [rows[name]["outcome"] for name in GOOD] == ["complete"] * 3
        _same_as_single_jobs(out, references)
        assert json.loads((out / "fleet.json").read_text())["cluster"]["local"] is False
    finally:
        for process in [*workers, scheduler]:
            _stop(process)


def _fleet_cli(drives: Path, out: Path, job: JobConfig, *extra: str) -> subprocess.Popen:
    inference = job.inference
    return subprocess.Popen(
        [
            sys.executable,
            str(ROOT / "run_batch.py"),
            "--fleet",
            str(drives),
            "--out",
            str(out),
            "--quiet",
            "--enet-weights",
            str(inference.enet_weights),
            "--lanenet-weights",
            str(inference.lanenet_weights),
            "--unit-frames",
            str(job.unit_frames),
            "--workers",
            "2",
            "--threads",
            "1",
            *extra,
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_the_client_killed_then_resumed_redoes_only_what_had_not_landed(fleet, tmp_path):
    drives, job, references = fleet
    out = tmp_path / "fleet"
    first = _fleet_cli(drives, out, job)
    deadline = time.monotonic() + 120
    while len(list(out.glob("*/.parts/*.parquet"))) < 3 and time.monotonic() < deadline:
        time.sleep(0.02)
    first.send_signal(signal.SIGKILL)
    first.wait(timeout=30)
    landed = {d: landed_units(out / d) for d in GOOD if (out / d / "progress.json").exists()}
    assert sum(landed.values()) >= 1
    second = _fleet_cli(drives, out, job, "--resume")
    _, err = second.communicate(timeout=300)
    assert second.returncode == 5, err  # the broken drive
    assert "drive broken failed" in err and "Traceback" not in err
    _same_as_single_jobs(out, references)
    for name, before in landed.items():
        sessions = json.loads((out / name / "progress.json").read_text())["sessions"]
        assert sessions[-1]["units_at_start"] == before  # what had landed was kept, not redone


def test_a_scheduler_that_does_not_answer_is_one_sentence(fleet, tmp_path):
    drives, job, _ = fleet
    config = FleetConfig(
        drives=drives, out_dir=tmp_path / "out", job=job, scheduler="tcp://127.0.0.1:9", connect_timeout_s=2
    )
    t0 = time.monotonic()
    with pytest.raises(FleetError, match=r"the Dask scheduler tcp://127\.0\.0\.1:9 does not answer") as err:
        run_fleet(config)
    assert time.monotonic() - t0 < 30 and "\n" not in str(err.value)
    run = subprocess.run(
        [
            sys.executable,
            str(ROOT / "run_batch.py"),
            "--fleet",
            str(drives),
            "--out",
            str(tmp_path / "o"),
            "--scheduler",
            "tcp://127.0.0.1:9",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 3 and "Traceback" not in run.stderr
    assert run.stderr.strip().splitlines()[-1].startswith("run_batch.py: error: the Dask scheduler")


def test_a_workers_memory_does_not_grow_with_the_units_it_has_done(fleet, shared, tmp_path):

    from distributed import Client, LocalCluster

    _, job, _ = fleet
    sizes = {"short": 24, "long": 120}
    for name, n in sizes.items():
        folder = tmp_path / name / "drive"
        folder.mkdir(parents=True)
        for i in range(n):
            shutil.copy(shared / CLIP / f"{i % 20 + 1}.jpg", folder / f"{i + 1}.jpg")
    peaks = {}
    with (
        LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        for name in sizes:
            config = FleetConfig(
                drives=tmp_path / name,
                out_dir=tmp_path / f"out_{name}",
                job=job,
                scheduler=cluster.scheduler_address,
                threads_per_worker=1,
            )
            run_fleet(config)
            (peak,) = client.run(peak_rss_kb).values()
            peaks[name] = peak
    # 12 units, then 60 more on the same worker process: its peak stays (the allocator's slack aside)
    assert peaks["long"] - peaks["short"] < 24 * 1024, peaks
