"""How fast ``roadconf eval road`` scores a finished job: frames/s of its stored maps alone, and with the
maps made again from the stored masks (targets: 100 and 20 frames/s at 1280x720 on a 2-core machine).

The real TuSimple clip three times over (60 frames at 1280x720) through ``run_batch.py`` with the real
checkpoints and ``--algorithms enet,lanenet,classical``; each frame gets a 1280x720 mask label (its lower
half road, its top rows ignored: the labels' content does not change the cost). The scoring runs in this
process (``evaluation.road_run.score_drive``), three times each way; the medians are reported.

    python -m benchmarks.bench_eval_road [--shared ../shared] [--repeats 3] [--json F]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.clip_job import clip_folder, mask_labels
from evaluation.road_labels import LabelSet
from evaluation.road_maps import MapMaker
from evaluation.road_run import score_drive

ROOT = Path(__file__).resolve().parents[1]


def _timed(folder: Path, labels: LabelSet, recompute: bool) -> tuple[float, int, int]:
    t0 = time.perf_counter()
    score, maker = score_drive(
        folder, labels, lambda run: MapMaker(run, folder, ["uniform"], recompute), set()
    )
    return time.perf_counter() - t0, len(score.frames), len(maker.names)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        frames = clip_folder(args.shared, Path(tmp) / "clip")
        out = Path(tmp) / "out"
        subprocess.run(
            [
                sys.executable,
                str(ROOT / "run_batch.py"),
                str(frames),
                "--out",
                str(out),
                "--quiet",
                "--algorithms",
                "enet,lanenet,classical",
                "--enet-weights",
                str(args.shared / "models/enet_cityscapes.pth"),
                "--lanenet-weights",
                str(args.shared / "models/lanenet_tusimple.pth"),
            ],
            check=True,
        )
        labels = LabelSet("mask", mask_labels(frames, Path(tmp) / "masks"))
        result = {}
        for name, recompute in (("stored", False), ("recomputed", True)):
            runs = [_timed(out, labels, recompute) for _ in range(args.repeats)]
            seconds = statistics.median(r[0] for r in runs)
            n, maps = runs[0][1], runs[0][2]
            result[name] = {
                "frames": n,
                "maps": maps,
                "seconds": round(seconds, 3),
                "frames_per_s": round(n / seconds, 1),
            }
            print(f"{name}: {n} frames, {maps} maps in {seconds:.2f} s: {n / seconds:.1f} frames/s")
        if args.json:
            args.json.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
