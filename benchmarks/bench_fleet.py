"""A fleet of drives on Dask against the single-drive job run drive after drive, side by side in one run.

Four drives of the real TuSimple clip at full size (20 frames each: a ROS1 bag, a ROS2 mcap bag of
JPEGs, two image folders), the real checkpoints, ``--unit-frames 8``:

- ``single``: ``run_job`` on each drive in turn (every core to the one job);
- ``fleet 1x2``: one worker process running the networks with 2 threads;
- ``fleet 2x1``: two worker processes with 1 thread each.

For each: wall time and frames/s of the whole batch. For the fleets, Dask's own overhead per unit
from its task stream (the time a worker was idle between units while units were waiting, plus the
transfer and deserialisation of the tasks), as a share of the units' compute time; the client's merge
(and report) time per drive; and a paper estimate of a 10-machine cluster on one hour of two cameras
(2 x 54,000 frames at 15 frames/s): its frames/s from the per-machine rate measured here and the merge,
which runs on the client, one drive at a time.

Usage: python -m benchmarks.bench_fleet [--shared ../shared] [--json F]
"""

from __future__ import annotations

import argparse
import itertools
import json
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from inference import InferenceConfig
from job import JobConfig, run_job
from job.fleet import FleetConfig, run_fleet
from reports.report import build_report
from testkit.bagmaker import ImageStream, tusimple_clip, write_ros1_bag, write_ros2_bag

ROOT = Path(__file__).resolve().parents[1]

CLIP = "frames/tusimple/clip_0601_1494452927854312215"


def make_drives(shared: Path, folder: Path) -> dict[str, tuple[Path, ...]]:
    clip = tusimple_clip(shared)
    folder.mkdir()
    write_ros1_bag(folder / "bag1.bag", ImageStream("/camera/image_raw", clip, "bgr8"))
    write_ros2_bag(folder / "bag2", ImageStream("/camera/compressed", clip, "jpeg"), storage="mcap")
    for name in ("images3", "images4"):
        (folder / name).mkdir()
        for n in range(1, 21):
            shutil.copy(shared / CLIP / f"{n}.jpg", folder / name / f"{n}.jpg")
    return {
        "bag1": (folder / "bag1.bag",),
        "bag2": (folder / "bag2",),
        "images3": (folder / "images3",),
        "images4": (folder / "images4",),
    }


def dask_overhead(stream: list[dict]) -> float:
    """Idle time of the workers between units (while some were waiting) plus the tasks' transfer and
    deserialisation, over the units' compute time."""
    by_worker: dict[str, list[tuple[float, float]]] = {}
    other = compute = 0.0
    for task in stream:
        for part in task["startstops"]:
            span = part["stop"] - part["start"]
            if part["action"] == "compute":
                by_worker.setdefault(task["worker"], []).append((part["start"], part["stop"]))
                compute += span
            else:
                other += span
    gaps = 0.0
    for spans in by_worker.values():
        spans.sort()
        gaps += sum(max(b[0] - a[1], 0.0) for a, b in itertools.pairwise(spans))
    return (gaps + other) / compute if compute else 0.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    from distributed import Client, LocalCluster

    models = args.shared.resolve() / "models"
    inference = InferenceConfig(
        enet_weights=models / "enet_cityscapes.pth",
        lanenet_weights=models / "lanenet_tusimple.pth",
        device="cpu",
    )
    results: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        drives = make_drives(args.shared, tmp_path / "drives")
        frames = 20 * len(drives)
        job = JobConfig(inputs=(), out_dir=tmp_path / "x", inference=inference, unit_frames=8)
        job = replace(job, progress="quiet")
        t0 = time.perf_counter()
        for name, inputs in drives.items():
            run_job(replace(job, inputs=inputs, out_dir=tmp_path / "single" / name, drive=name))
        wall = time.perf_counter() - t0
        results["single"] = {"wall_s": round(wall, 2), "frames_per_s": round(frames / wall, 2)}
        for workers, threads in ((1, 2), (2, 1)):
            with (
                LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
                ) as cluster,
                Client(cluster) as client,
            ):
                out = tmp_path / f"fleet{workers}"
                where = {"scheduler": cluster.scheduler_address, "threads_per_worker": threads}
                config = FleetConfig(drives=tmp_path / "drives", out_dir=out, job=job, **where)
                client.get_task_stream()  # start recording
                t0 = time.perf_counter()
                result = run_fleet(config)
                wall = time.perf_counter() - t0
                stream = client.get_task_stream()
            units = [t for t in stream if str(t.get("key", "")).startswith("roadconf-")]
            compute = [
                p["stop"] - p["start"] for t in units for p in t["startstops"] if p["action"] == "compute"
            ]
            runs = [json.loads((out / d / "run.json").read_text()) for d in drives]
            finish = [r["sessions"][-1]["finish_s"] for r in runs]
            t1 = time.perf_counter()
            build_report(out / "bag1")  # the report alone: a fixed cost, not a per-frame one
            report_s = time.perf_counter() - t1
            results[f"fleet {workers}x{threads}"] = {
                "wall_s": round(wall, 2),
                "frames_per_s": round(frames / wall, 2),
                "complete": sum(r["outcome"] == "complete" for r in result.rows),
                "units": len(units),
                "unit_compute_s_median": round(sorted(compute)[len(compute) // 2], 3),
                "dask_overhead_share": round(dask_overhead(units), 4),
                "merge_and_report_s_per_drive": round(sum(finish) / len(finish), 2),
                "report_s_per_drive": round(report_s, 2),
            }
            name = f"fleet {workers}x{threads}"
            print(json.dumps({name: results[name]}), flush=True)
    best = max((v for k, v in results.items() if k.startswith("fleet")), key=lambda v: v["frames_per_s"])
    hour = 2 * 54_000
    per_machine = best["frames_per_s"]
    merge_per_frame = max(best["merge_and_report_s_per_drive"] - best["report_s_per_drive"], 0.0) / 20
    # ten machines run units side by side; the client merges each drive after its last unit, so only the
    # last drive's merge (and report) adds to the wall time (the others overlap with processing)
    processing = hour / (10 * per_machine)
    last_merge = merge_per_frame * 54_000 + best["report_s_per_drive"]
    results["estimate_10_machines_one_hour_two_cameras"] = {
        "frames": hour,
        "per_machine_frames_per_s": per_machine,
        "processing_s": round(processing),
        "last_drive_merge_s": round(last_merge),
        "frames_per_s": round(hour / (processing + last_merge), 1),
        "hours": round((processing + last_merge) / 3600, 2),
    }
    print(json.dumps(results, indent=1))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
