"""Whether a fleet's limit is the cluster, not its client: throughput against the loop, the client's cost per
unit, and from those the size of cluster the client could drive.

1. ``throughput``: D drives of F real frames each (ROS1 bags of the shared TuSimple clip at 512x288,
   JPEG), the real checkpoints, default units of 64 frames: the drives one after another (``run_job``,
   every core to the one job) against a fleet of 1 worker x 2 threads and of 2 workers x 1 thread on a
   local cluster; frames/s of each, and per drive the finish after its last unit (its merge's end,
   run.json, the report: on a worker).
2. ``client``: many small units (the real checkpoints cut to 64x32, frames 128x72, units of one frame
   and of three) on a cluster started with Dask's own tools (``dask scheduler``, ``dask worker
   --nworkers W``: the scheduler out of the client's process): the client process's CPU seconds
   (user + system, every thread of it: Dask's client included) over each fleet's run; from the two,
   the marginal cost of a unit and the cost of a drive (opening it, its finish's bookkeeping).
3. The estimate, for an hour of two cameras (108,000 frames) on 10 and on 100 of these machines: each
   machine's frames/s (the best fleet of 1.), the client's load (units/s x its cost per unit), the
   cluster size at which the client would be busy all the time, and what the shared file system must
   carry per machine (each frame's part files written and read once by the merge, its outputs written
   once).

    .venv/bin/python -m benchmarks.bench_fleet_scale [--shared ../shared] [--drives 2] [--frames 300]
        [--workers 8] [--fleets 1x2,2x1] [--skip-client] [--skip-throughput] [--json F]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from inference import InferenceConfig
from job import JobConfig, run_job
from job.fleet import FleetConfig, run_fleet
from testkit.bagmaker import ImageStream, tusimple_clip, write_ros1_bag
from testkit.job_support import small_checkpoints

ROOT = Path(__file__).resolve().parents[1]

HOUR_TWO_CAMERAS = 2 * 54_000


def _drives(shared: Path, folder: Path, drives: int, frames: int, size: tuple[int, int]) -> Path:
    clip = tusimple_clip(shared, size=size)
    folder.mkdir(parents=True)
    for d in range(drives):
        images = [clip[(i + d) % len(clip)] for i in range(frames)]
        write_ros1_bag(folder / f"drive{d}.bag", ImageStream("/camera/image_raw/compressed", images, "jpeg"))
    return folder


def _cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _finishes(out: Path) -> list[float]:
    return [
        json.loads(p.read_text())["sessions"][-1].get("finish_s") or 0.0
        for p in sorted(out.glob("*/progress.json"))
    ]


def _merge_ms_per_frame(out: Path) -> float:
    """The streaming merge's milliseconds a frame in the single jobs under ``out`` (their sessions'
    ``streamed_merge_s``): how fast one drive's merge, serial in one process, takes frames in."""
    sessions = [json.loads(p.read_text())["sessions"][-1] for p in sorted(out.glob("*/progress.json"))]
    merged = sum(s.get("streamed_merge_s") or 0.0 for s in sessions)
    return round(1000 * merged / sum(s["frames"] for s in sessions), 3)


def throughput(shared: Path, tmp: Path, drives: int, frames: int, fleets: list[tuple[int, int]]) -> dict:
    folder = _drives(shared, tmp / "drives", drives, frames, (512, 288))
    models = shared / "models"
    inference = InferenceConfig(
        enet_weights=models / "enet_cityscapes.pth",
        lanenet_weights=models / "lanenet_tusimple.pth",
        device="cpu",
    )
    job = JobConfig(inputs=(), out_dir=tmp / "x", inference=inference, progress="quiet")
    total = drives * frames
    results: dict = {}
    t0 = time.perf_counter()
    for bag in sorted(folder.glob("*.bag")):
        run_job(replace(job, inputs=(bag,), out_dir=tmp / "loop" / bag.stem, drive=bag.stem))
    wall = time.perf_counter() - t0
    results["loop"] = {
        "wall_s": round(wall, 1),
        "frames_per_s": round(total / wall, 3),
        "finish_s_per_drive": _finishes(tmp / "loop"),
        "merge_ms_per_frame": _merge_ms_per_frame(tmp / "loop"),
    }
    print(json.dumps({"loop": results["loop"]}), flush=True)
    for workers, threads in fleets:
        out = tmp / f"fleet{workers}x{threads}"
        config = FleetConfig(drives=folder, out_dir=out, job=job, workers=workers, threads_per_worker=threads)
        t0 = time.perf_counter()
        result = run_fleet(config)
        wall = time.perf_counter() - t0
        name = f"fleet {workers}x{threads}"
        results[name] = {
            "wall_s": round(wall, 1),
            "frames_per_s": round(total / wall, 3),
            "against_loop": round(results["loop"]["wall_s"] / wall, 3),
            "complete": sum(r["outcome"] == "complete" for r in result.rows),
            "finish_s_per_drive": _finishes(out),
        }
        print(json.dumps({name: results[name]}), flush=True)
    outputs = sum(p.stat().st_size for p in (tmp / "loop").glob("*/*") if p.is_file())
    results["output_bytes_per_frame"] = round(outputs / total)
    return results


def _dask_cluster(tmp: Path, workers: int) -> tuple[Path, list[subprocess.Popen]]:
    """``dask scheduler`` and ``dask worker --nworkers W``, as a user starts a cluster: the scheduler
    in a process of its own, so that the client process's CPU is the client's alone."""
    dask = Path(sys.executable).parent / "dask"
    address = tmp / "scheduler.json"
    log = open(tmp / "dask.log", "ab")  # noqa: SIM115 (the processes' output, kept with them)
    start = {"stdout": log, "stderr": subprocess.STDOUT, "start_new_session": True}
    scheduler = subprocess.Popen(
        [str(dask), "scheduler", "--scheduler-file", str(address), "--port", "0", "--no-dashboard"], **start
    )
    while not address.exists():
        time.sleep(0.1)
    worker = subprocess.Popen(
        [
            str(dask),
            "worker",
            "--scheduler-file",
            str(address),
            "--nworkers",
            str(workers),
            "--nthreads",
            "1",
            "--no-dashboard",
        ],
        **start,
    )
    return address, [worker, scheduler]


def client_cost(shared: Path, tmp: Path, workers: int, drives: int = 4, frames: int = 60) -> dict:
    """The client process's CPU per unit landed, at units of 1 and of 3 frames (per-drive costs apart:
    the difference over the difference in units is one unit's marginal cost)."""
    from distributed import Client

    folder = _drives(shared, tmp / "small", drives, frames, (128, 72))
    enet, lanenet = small_checkpoints(shared, tmp, size=(64, 32))
    inference = InferenceConfig(enet_weights=enet, lanenet_weights=lanenet, device="cpu", threads=1)
    job = JobConfig(inputs=(), out_dir=tmp / "x", inference=inference, progress="quiet", unit_frames=1)
    address, processes = _dask_cluster(tmp, workers)
    runs = {}
    try:
        with Client(scheduler_file=str(address)) as client:
            client.wait_for_workers(workers, timeout=120)
        config = FleetConfig(
            drives=folder, out_dir=tmp / "warm", job=job, scheduler=str(address), threads_per_worker=1
        )
        run_fleet(config)  # the workers' networks loaded
        for unit_frames in (1, 3):
            out = tmp / f"client{unit_frames}"
            sized = replace(config, out_dir=out, job=replace(job, unit_frames=unit_frames))
            cpu0, t0 = _cpu_s(), time.perf_counter()
            result = run_fleet(sized)
            cpu, wall = _cpu_s() - cpu0, time.perf_counter() - t0
            units = sum(r["units"] or 0 for r in result.rows)
            runs[unit_frames] = {
                "units": units,
                "wall_s": round(wall, 2),
                "client_cpu_s": round(cpu, 3),
                "client_cpu_ms_per_unit": round(1000 * cpu / units, 2),
                "units_per_s": round(units / wall, 1),
            }
    finally:
        for process in processes:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=30)
    one, three = runs[1], runs[3]
    marginal = (one["client_cpu_s"] - three["client_cpu_s"]) / (one["units"] - three["units"])
    per_drive = (one["client_cpu_s"] - marginal * one["units"]) / drives
    return {
        "workers": workers,
        "drives": drives,
        "runs_by_unit_frames": runs,
        "client_cpu_ms_per_unit": round(1000 * marginal, 2),
        "client_cpu_s_per_drive": round(per_drive, 3),
    }


def estimate(through: dict, client: dict, unit_frames: int = 64) -> dict:
    best = max((v for k, v in through.items() if k.startswith("fleet")), key=lambda v: v["frames_per_s"])
    per_machine = best["frames_per_s"]
    cost = client["client_cpu_ms_per_unit"] / 1000
    unit_s = unit_frames / per_machine  # a machine lands a 64-frame unit this often
    limit = unit_s / cost  # machines whose units keep the client busy all the time
    finish = max(max(best["finish_s_per_drive"] or [0.0]), 0.0)
    per_frame = through["output_bytes_per_frame"]
    # one drive's merge is serial (one actor): it takes frames in no faster than this
    merge_rate = 1000 / through["loop"]["merge_ms_per_frame"]
    out = {
        "per_machine_frames_per_s": per_machine,
        "client_s_per_unit": cost,
        "machines_at_which_the_client_is_busy_all_the_time": round(limit),
        "one_drive_merge_frames_per_s": round(merge_rate, 1),
        "machines_one_drive_s_merge_keeps_up_with": round(merge_rate / per_machine),
    }
    for machines in (10, 100):
        processing = HOUR_TWO_CAMERAS / (machines * per_machine)
        merged = HOUR_TWO_CAMERAS / merge_rate  # the hour as one drive: its merge the limit past that
        out[f"{machines}_machines"] = {
            "hours": round((processing + finish) / 3600, 3),
            "hours_as_one_drive": round((max(processing, merged) + finish) / 3600, 3),
            "client_busy_share": round(machines / limit, 4),
            "finish_after_last_unit_s": finish,
            # parts written then read by the merge (about the outputs' size), the outputs written once
            "shared_fs_mb_per_s_per_machine": round(3 * per_frame * per_machine / 1e6, 2),
            "shared_fs_mb_per_s_total": round(3 * per_frame * per_machine * machines / 1e6, 1),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--drives", type=int, default=2)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--workers", type=int, default=8)
    ap.add_argument("--fleets", default="1x2,2x1", help="the fleets measured: WORKERSxTHREADS, ...")
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--skip-client", action="store_true")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    shared = args.shared.resolve()
    results: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        if not args.skip_client:
            results["client"] = client_cost(shared, Path(tmp) / "c", args.workers)
            print(json.dumps({"client": results["client"]}), flush=True)
        if not args.skip_throughput:
            fleets = [tuple(int(n) for n in f.split("x")) for f in args.fleets.split(",")]
            results["throughput"] = throughput(shared, Path(tmp) / "t", args.drives, args.frames, fleets)
            if "client" in results:
                results["estimate"] = estimate(results["throughput"], results["client"])
    print(json.dumps(results, indent=1))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
