"""How fast ``roadconf compare`` compares two finished jobs from their stored outputs: frames/s of the
whole comparison (compare.parquet, compare.mcap with both runs' regions, the page), against the
target of 100 frames/s at 1280x720 on a 2-core machine; and with labels (both runs scored per frame).

The real TuSimple clip 15 times over (300 frames at 1280x720; ``--times``) through ``run_batch.py``
with the real checkpoints, as ``enet,lanenet`` (A) and ``enet,lanenet,classical`` (B); for the
labelled run each frame gets a 1280x720 mask label (its lower half road, its top rows ignored: their
content does not change the cost). The comparison runs in this process (``comparison.compare_runs``),
three times each way; the medians are reported. A drive's page (its 12 frames that changed most,
the plot along the drive) costs about the same whatever the drive's length, so a drive of 300 frames
is measured, not one of 60: a real drive has thousands.

    python -m benchmarks.bench_compare [--shared ../shared] [--times 15] [--repeats 3] [--json F]
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.clip_job import clip_folder, mask_labels
from comparison import CompareConfig, compare_runs

ROOT = Path(__file__).resolve().parents[1]


def _job(shared: Path, frames: Path, out: Path, algorithms: str) -> None:
    weights = ["--enet-weights", str(shared / "models/enet_cityscapes.pth")]
    weights += ["--lanenet-weights", str(shared / "models/lanenet_tusimple.pth")]
    command = [sys.executable, str(ROOT / "run_batch.py"), str(frames), "--out", str(out), "--quiet"]
    subprocess.run([*command, "--algorithms", algorithms, *weights], check=True)


def _timed(config: CompareConfig) -> tuple[float, int]:
    shutil.rmtree(config.out, ignore_errors=True)
    t0 = time.perf_counter()
    result = compare_runs(config)
    return time.perf_counter() - t0, result["summary"]["frames_compared"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--times", type=int, default=15, help="the clip this many times over")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        frames = clip_folder(args.shared, tmp / "clip", args.times)
        a, b = tmp / "a", tmp / "b"
        _job(args.shared, frames, a, "enet,lanenet")
        _job(args.shared, frames, b, "enet,lanenet,classical")
        masks = mask_labels(frames, tmp / "masks")
        result = {}
        for name, extra in (("stored", {}), ("labelled", {"labels": masks, "format": "mask"})):
            config = CompareConfig(a, b, tmp / "cmp", **extra)
            runs = [_timed(config) for _ in range(args.repeats)]
            seconds = statistics.median(r[0] for r in runs)
            n = runs[0][1]
            result[name] = {"frames": n, "seconds": round(seconds, 3), "frames_per_s": round(n / seconds, 1)}
            print(f"{name}: {n} frames in {seconds:.2f} s: {n / seconds:.1f} frames/s")
        if args.json:
            args.json.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
