"""Peak RSS of the whole batch job against the length of the drive, each length in its own process.

A ROS1 bag of N real TuSimple frames (JPEG 256x144, the 20 frames of the shared clip over and over) goes
through ``run_job`` with the real checkpoints at a 64x32 input size (small, so that thousands of frames
take a minute) in batches of 32. Each process reports its peak RSS after every unit of work and at the
very end (after the merge, run.json and the report); the reference is the shortest drive's peak.

    .venv/bin/python -m benchmarks.bench_job_memory [--shared ../shared] [--frames 500 2000 8000]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from testkit.bagmaker import ImageStream, tusimple_clip, write_ros1_bag
from testkit.job_support import small_checkpoints
from testkit.peak_memory import JOB_DRIVER as DRIVER

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--frames", type=int, nargs="+", default=[500, 2000, 8000])
    args = ap.parse_args()
    clip = tusimple_clip(args.shared, size=(256, 144))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        enet, lanenet = small_checkpoints(args.shared, folder, size=(64, 32))
        driver = folder / "driver.py"
        driver.write_text(DRIVER.format(root=str(ROOT)))
        for n in sorted(args.frames):
            frames = [clip[i % len(clip)] for i in range(n)]
            bag = write_ros1_bag(folder / f"drive_{n}.bag", ImageStream("/cam/compressed", frames, "jpeg"))
            run = subprocess.run(
                [sys.executable, str(driver), str(bag), str(folder / f"out_{n}"), str(enet), str(lanenet)],
                capture_output=True,
                text=True,
                check=True,
            )
            result = json.loads(run.stdout.strip().splitlines()[-1])
            units = result["units"]
            rows.append(
                {
                    "frames": n,
                    "peak_after_first_unit_mib": round(units[0][2] / 1024, 1),
                    "peak_after_last_unit_mib": round(units[-1][2] / 1024, 1),
                    "peak_whole_job_mib": round(result["end_kb"] / 1024, 1),
                }
            )
            bag.unlink()
    base = rows[0]["peak_whole_job_mib"]
    for row in rows:
        row["whole_job_vs_shortest"] = round(row["peak_whole_job_mib"] / base, 3)
        print(json.dumps(row))


if __name__ == "__main__":
    main()
