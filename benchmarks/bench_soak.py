"""The soak: a drive as long as users record (an hour is 54,000 frames a camera), and whether every stage
after the networks stays bounded in memory by it.

For each length N (default 10,000 and 100,000 frames), a ROS1 bag of N real TuSimple frames (JPEG
128x72, the 20 frames of the shared clip over and over) goes through ``run_job`` in its own process,
with the real checkpoints at a 64x32 input size and a 64x32 output (small, so that 100,000 frames take
minutes) in batches of 32 and the default units of 64 frames, the models built before the first
measured run (a warm model cache, as after a user's first job). Each run reports the peak RSS of the
whole job (the merge, run.json and the report included), its wall time and the report's, the size of
progress.json at its largest (after the last unit) and at the end, and then the wall time and peak RSS
of ``--resume`` (``run_job(resume=True)`` in a new process) on the finished job. The target: the peak
at 100,000 frames within 10 % of the peak at 10,000.

    .venv/bin/python -m benchmarks.bench_soak [--shared ../shared] [--frames 10000 100000]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from testkit.bagmaker import ImageStream, tusimple_clip, write_ros1_bag
from testkit.job_support import small_checkpoints

ROOT = Path(__file__).resolve().parents[1]

DRIVER = """
import json, sys, time
sys.path.insert(0, {root!r})
from testkit.peak_memory import peak_rss_kb
from pathlib import Path
from fusion.config import FusionConfig
from inference.config import InferenceConfig
from job import JobConfig
import job.drive_job as drive_job
import job.manifest as manifest

bag, out, enet, lanenet = map(Path, sys.argv[1:5])
resume = sys.argv[5:] == ["resume"]
spent, largest = {{"report": 0.0}}, [0]
import job.finish as finish
build = finish.build_report
def timed_report(*args, **kwargs):
    t0 = time.perf_counter()
    try:
        return build(*args, **kwargs)
    finally:
        spent["report"] += time.perf_counter() - t0
finish.build_report = timed_report
save = manifest.JobManifest.save
def measured_save(self, out_dir):
    path = save(self, out_dir)
    largest[0] = max(largest[0], path.stat().st_size)
    return path
manifest.JobManifest.save = measured_save
config = JobConfig(
    inputs=(bag,), out_dir=out, progress="quiet",
    inference=InferenceConfig(
        enet_weights=enet, lanenet_weights=lanenet, device="cpu", threads=1, batch_size=32
    ),
    fusion=FusionConfig(output_size=(64, 32)),
)
t0 = time.perf_counter()
result = drive_job.run_job(config, resume=resume)
print(json.dumps({{
    "rows": result.total, "units": result.units, "wall_s": time.perf_counter() - t0,
    "report_s": spent["report"], "peak_kb": peak_rss_kb(),
    "progress_largest_bytes": largest[0], "progress_end_bytes": (out / "progress.json").stat().st_size,
}}))
"""


def _run(driver: Path, bag: Path, out: Path, enet: Path, lanenet: Path, *mode: str) -> dict:
    """The driver's figures, and the wall time of its whole process (start-up and imports included)."""
    t0 = time.perf_counter()
    run = subprocess.run(
        [sys.executable, str(driver), str(bag), str(out), str(enet), str(lanenet), *mode],
        capture_output=True,
        text=True,
        check=False,
    )
    if run.returncode != 0:
        raise SystemExit(f"the job in {out} failed: {run.stderr[-3000:]}")
    return {**json.loads(run.stdout.strip().splitlines()[-1]), "process_s": time.perf_counter() - t0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--frames", type=int, nargs="+", default=[10_000, 100_000])
    args = ap.parse_args()
    clip = tusimple_clip(args.shared, size=(128, 72))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        enet, lanenet = small_checkpoints(args.shared, folder, size=(64, 32))
        driver = folder / "driver.py"
        driver.write_text(DRIVER.format(root=str(ROOT)))
        # the checkpoints' models built once first, so that no measured run pays (and peaks with) the
        # build: a user's model cache is warm after the first job
        warm = write_ros1_bag(folder / "warm.bag", ImageStream("/cam/compressed", clip[:4], "jpeg"))
        _run(driver, warm, folder / "out_warm", enet, lanenet)
        for n in sorted(args.frames):
            t0 = time.perf_counter()
            frames = [clip[i % len(clip)] for i in range(n)]
            bag = write_ros1_bag(folder / f"drive_{n}.bag", ImageStream("/cam/compressed", frames, "jpeg"))
            made = time.perf_counter() - t0
            out = folder / f"out_{n}"
            result = _run(driver, bag, out, enet, lanenet)
            again = _run(driver, bag, out, enet, lanenet, "resume")
            result.update(resume_s=again["process_s"], resume_peak_kb=again["peak_kb"], frames=n, made_s=made)
            result["bag_mb"] = bag.stat().st_size / 1e6
            rows.append(result)
            r = result
            mib = {k: r[k] / 1024 for k in ("peak_kb", "resume_peak_kb")}
            kib = {k: r[k] / 1024 for k in ("progress_largest_bytes", "progress_end_bytes")}
            print(
                f"{n:>7,} frames ({r['units']} units, bag {r['bag_mb']:.0f} MB made in {made:.0f} s): job "
                f"{r['wall_s']:.0f} s ({n / r['wall_s']:.0f} frames/s), peak RSS {mib['peak_kb']:.1f} MiB; "
                f"report {r['report_s']:.1f} s; progress.json {kib['progress_largest_bytes']:.1f} KiB at "
                f"most, {kib['progress_end_bytes']:.1f} KiB at the end; --resume of the finished job "
                f"{r['resume_s']:.1f} s, peak RSS {mib['resume_peak_kb']:.1f} MiB",
                flush=True,
            )
            bag.unlink()
    base = rows[0]
    for r in rows[1:]:
        growth = r["peak_kb"] / base["peak_kb"] - 1
        print(
            f"peak RSS at {r['frames']:,} frames is {100 * growth:+.1f} % of that at {base['frames']:,} "
            f"(target: within 10 %)"
        )


if __name__ == "__main__":
    main()
