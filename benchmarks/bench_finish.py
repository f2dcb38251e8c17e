"""What is left of a job once its last unit lands: the finish (merge, temporal pass, run.json, report) as a
share of the job's processing time.

A ROS1 bag of N real TuSimple frames (the shared clip's 20 frames at 512x288, JPEG, over and over)
through ``run_job`` in its own process with the real checkpoints and default settings (units of 64
frames). From ``progress.json``'s session: the processing time (start-up and the units) and the finish
(everything after the last unit landed: what the streaming finish had not done yet, run.json and the
report). The goal: the finish at most 1 % of the processing time.

    .venv/bin/python -m benchmarks.bench_finish [--shared ../shared] [--frames 400 4000] [--json F]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from testkit.bagmaker import ImageStream, tusimple_clip, write_ros1_bag

ROOT = Path(__file__).resolve().parents[1]

DRIVER = """
import json, sys, time
sys.path.insert(0, {root!r})
from pathlib import Path
from inference.config import InferenceConfig
from job import JobConfig, run_job

bag, out, models = map(Path, sys.argv[1:4])
config = JobConfig(
    inputs=(bag,), out_dir=out, progress="quiet",
    inference=InferenceConfig(enet_weights=models / "enet_cityscapes.pth",
                              lanenet_weights=models / "lanenet_tusimple.pth", device="cpu"),
)
t0 = time.perf_counter()
result = run_job(config)
wall = time.perf_counter() - t0
session = json.loads((out / "progress.json").read_text())["sessions"][-1]
run = json.loads((out / "run.json").read_text())
print(json.dumps({{"rows": result.total, "wall_s": wall, "finish_s": session["finish_s"],
                  "merge_s": session.get("merge_s"), "report_s": session.get("report_s"),
                  "streamed_merge_s": session.get("streamed_merge_s"), "timing": run["timing"]}}))
"""


def measure(shared: Path, frames: int, tmp: Path) -> dict:
    clip = tusimple_clip(shared, size=(512, 288))
    images = [clip[i % len(clip)] for i in range(frames)]
    bag = write_ros1_bag(
        tmp / f"drive{frames}.bag", ImageStream("/camera/image_raw/compressed", images, "jpeg")
    )
    driver = tmp / "driver.py"
    driver.write_text(DRIVER.format(root=str(ROOT)), encoding="utf-8")
    out = tmp / f"out{frames}"
    done = subprocess.run(
        [sys.executable, str(driver), str(bag), str(out), str(shared / "models")],
        capture_output=True,
        text=True,
        check=True,
    )
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    processing = figures["wall_s"] - figures["finish_s"]
    figures["processing_s"] = round(processing, 2)
    figures["finish_share"] = round(figures["finish_s"] / processing, 5)
    return figures


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--frames", type=int, nargs="+", default=[400, 4000])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--keep", type=Path, help="a folder to keep the jobs' outputs in")
    args = ap.parse_args()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        where = args.keep or Path(tmp)
        where.mkdir(parents=True, exist_ok=True)
        for n in args.frames:
            results[n] = measure(args.shared.resolve(), n, where)
            r = results[n]
            print(
                f"{n} frames: processing {r['processing_s']:.1f} s, finish {r['finish_s']:.2f} s "
                f"({100 * r['finish_share']:.2f} %): {json.dumps(r)}",
                flush=True,
            )
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
