"""Speed of the batch job against the originals' per-frame pipeline, side by side in one run.

On the same 60 full-size TuSimple frames (1280x720, an image folder of the real clip three times over),
with the real checkpoints and every core, each measured as a whole process (start-up included):

- ``reference``: the original implementations' per-frame pipeline (``reference_pipeline.py``);
- ``exact``: ``run_batch.py`` as it runs by default (OpenVINO, fp32);
- ``fast``: ``run_batch.py --precision bf16``;
- ``torch``: ``run_batch.py --runtime torch`` (the reference runtime; the previous default);
- ``floor_exact`` / ``floor_fast``: the two networks alone on the same frames, submitted as the job
  submits them (a batch ahead), no decode, clustering, fusion or writing: 1 - floor / steady is the
  share of a steady frame that is not network forward.

For each job: its whole-process time, the start-up, steady and whole-job frames/s its run.json
reports, and the check whole <= 1.3 x 60 x steady frame time. Start-up paid once: the exact job runs
first with an empty model cache (it builds the OpenVINO models) and then again with it warm.

The 5x target is judged on the median of ``--pairs`` alternating pairs (the exact job, then the
reference): on these shared machines one process of either side can take 30 % longer than the next.

Usage: python -m benchmarks.bench_speed [--shared ../shared] [--skip-reference] [--pairs 3] [--json F]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.clip_job import clip_folder

ROOT = Path(__file__).resolve().parents[1]


def _floor(folder: Path, shared: Path, precision: str) -> None:
    """(in a subprocess) ms per frame of both networks alone, pipelined as the job runs them."""
    import cv2

    from inference import InferenceConfig
    from inference.runner import NetworkRunner

    runner = NetworkRunner(
        InferenceConfig(
            enet_weights=shared / "models" / "enet_cityscapes.pth",
            lanenet_weights=shared / "models" / "lanenet_tusimple.pth",
            device="cpu",
            precision=precision,
        )
    )
    images = [cv2.imread(str(p)) for p in sorted(folder.glob("*.jpg"), key=lambda p: int(p.stem))]
    n = runner.batch_size
    t0 = time.perf_counter()
    pending = None
    for i in range(0, len(images), n):
        started = (runner.segmenter.submit(images[i : i + n]), runner.lane_detector.submit(images[i : i + n]))
        if pending:
            for p in pending:
                p.result()
        pending = started
    for p in pending or ():
        p.result()
    print(json.dumps({"ms_per_frame": 1000 * (time.perf_counter() - t0) / len(images)}))


def _run(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, str]:
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, check=False)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed: {done.stderr[-2000:]}")
    return wall, done.stdout


def _job(folder: Path, out: Path, shared: Path, extra: list[str], env: dict[str, str]) -> dict:
    cmd = [
        sys.executable,
        "run_batch.py",
        str(folder),
        "--out",
        str(out),
        "--quiet",
        "--enet-weights",
        str(shared / "models" / "enet_cityscapes.pth"),
        "--lanenet-weights",
        str(shared / "models" / "lanenet_tusimple.pth"),
        *extra,
    ]
    wall, _ = _run(cmd, env)
    timing = json.loads((out / "run.json").read_text())["timing"]
    steady_ms = 1000 / timing["steady_frames_per_s"]
    return {
        "whole_process_s": round(wall, 2),
        "startup_s": timing["startup_s"],
        "steady_frames_per_s": timing["steady_frames_per_s"],
        "whole_job_frames_per_s": round(60 / wall, 2),
        "steady_ms_per_frame": round(steady_ms, 1),
        "whole_over_steady_x60": round(wall / (60 * steady_ms / 1000), 3),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--skip-reference", action="store_true")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--pairs", type=int, default=3, help="exact job and reference, alternating (default 3)")
    ap.add_argument("--floor", nargs=2, metavar=("FOLDER", "PRECISION"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    shared = args.shared.resolve()
    if args.floor:
        _floor(Path(args.floor[0]), shared, args.floor[1])
        return
    results: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = clip_folder(shared, Path(tmp) / "frames")
        cache = Path(tmp) / "cache"
        env = {**os.environ, "ROADCONF_CACHE": str(cache)}
        results["exact_cold_cache"] = _job(folder, Path(tmp) / "cold", shared, [], env)
        modes = {"exact": [], "fast": ["--precision", "bf16"], "torch": ["--runtime", "torch"]}
        for name, extra in modes.items():
            results[name] = _job(folder, Path(tmp) / name, shared, extra, env)
            print(name, json.dumps(results[name]), flush=True)
        for name, precision in (("floor_exact", "fp32"), ("floor_fast", "bf16")):
            cmd = [sys.executable, __file__, "--shared", str(shared), "--floor", str(folder), precision]
            _, out = _run(cmd, env)
            results[name] = json.loads(out.strip().splitlines()[-1])
        if not args.skip_reference:
            results["pairs"] = []  # alternating, so that a drift of the machine hits both sides
            for pair in range(max(args.pairs, 1)):
                exact = _job(folder, Path(tmp) / f"exact_pair{pair}", shared, [], env)
                wall, out = _run(
                    [
                        sys.executable,
                        str(ROOT / "benchmarks" / "reference_pipeline.py"),
                        str(folder),
                        "--shared",
                        str(shared),
                    ]
                )
                stages = json.loads(out.strip().splitlines()[-1])
                results["pairs"].append(
                    {
                        "exact_s": exact["whole_process_s"],
                        "reference_s": round(wall, 2),
                        "x": round(wall / exact["whole_process_s"], 2),
                    }
                )
                print("pair", json.dumps(results["pairs"][-1]), flush=True)
                if pair == 0:
                    results["reference"] = stages  # its stages' ms a frame, from the first pair
            # the other modes against the reference's median
            references = [p["reference_s"] for p in results["pairs"]]
            results["reference"]["whole_process_s"] = statistics.median(references)
    for mode, floor in (("exact", "floor_exact"), ("fast", "floor_fast")):
        share = 1 - results[floor]["ms_per_frame"] / results[mode]["steady_ms_per_frame"]
        results[mode]["not_forward_share"] = round(share, 3)
        if "reference" in results:
            ratio = results["reference"]["whole_process_s"] / results[mode]["whole_process_s"]
            results[mode]["x_faster_than_reference"] = round(ratio, 2)
    if results.get("pairs"):
        results["exact"]["x_faster_median_of_pairs"] = statistics.median(p["x"] for p in results["pairs"])
    print(json.dumps(results, indent=1))
    targets = {
        "exact steady >= 6 frames/s": results["exact"]["steady_frames_per_s"] >= 6,
        "fast steady >= 10 frames/s": results["fast"]["steady_frames_per_s"] >= 10,
        "exact whole process >= 5x the reference (median of the pairs)": (
            results["exact"].get("x_faster_median_of_pairs", 0) >= 5
        ),
        "whole <= 1.3 x 60 x steady (exact, fast)": all(
            results[m]["whole_over_steady_x60"] <= 1.3 for m in ("exact", "fast")
        ),
        "not forward <= 10 % (exact, fast)": all(
            results[m]["not_forward_share"] <= 0.10 for m in ("exact", "fast")
        ),
    }
    for what, met in targets.items():
        print(f"{'met' if met else 'NOT met'}: {what}")
    if args.json:
        args.json.write_text(json.dumps({"results": results, "targets": targets}, indent=1))


if __name__ == "__main__":
    main()
