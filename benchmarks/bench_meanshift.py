"""Benchmark: sklearn's MeanShift against ours, side by side in one run, at 1 and 2 threads.

Cases: the two LaneNet embeddings in ``../shared/models/expected`` (lane pixels of the original
binary output, rows 0-49 cleared, through ``cluster_lane_pixels``), a large synthetic case of
Gaussian lane-like blobs (``mean_shift`` on the points), and, ours only, a frame where every pixel
below the horizon is a lane pixel, with and without the cap. For each case the two methods run
alternately ``--repeats`` times after a warm-up; the report gives the median ms, the speed-up
(sklearn / ours) and the adjusted Rand index between the two. The target is >= 15x and ARI >= 0.99;
``--check`` makes the exit status say whether every case met it.

    .venv/bin/python -m benchmarks.bench_meanshift [--threads 1,2] [--repeats 5] [--check]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import torch
from sklearn.metrics import adjusted_rand_score
from threadpoolctl import threadpool_limits

from inference.meanshift import cluster_lane_pixels, mean_shift, sklearn_mean_shift

ROOT = Path(__file__).resolve().parents[1]
FRAMES = ("aveiro_street", "clip_0601_1494452927854312215_20")
HORIZON_ROWS = 50
TARGET_SPEEDUP = 15.0
TARGET_ARI = 0.99


def shared_dir(given: str | None) -> Path:
    path = Path(given or os.environ.get("ROADCONF_SHARED") or ROOT.parent / "shared")
    if not (path / "models" / "expected").is_dir():
        sys.exit(f"bench_meanshift: {path}/models/expected not found; pass --shared.")
    return path


def real_cases(shared: Path) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, embedding (4, 256, 512) float16, lane mask) for each reference frame."""
    folder = shared / "models" / "expected"
    cases = []
    for name in FRAMES:
        binary = cv2.imread(str(folder / f"{name}.lanenet_512x256_binary.png"), cv2.IMREAD_UNCHANGED)
        mask = binary.astype(bool)
        mask[:HORIZON_ROWS] = False
        cases.append((name, np.load(folder / f"{name}.lanenet_512x256_embedding_f16.npy"), mask))
    return cases


def synthetic_points(n: int, lanes: int = 6, seed: int = 0) -> np.ndarray:
    """``n`` 4-D points in ``lanes`` elongated blobs about as far apart and as wide as LaneNet's."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(size=(lanes, 4))
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=-1)[np.triu_indices(lanes, 1)]
    centres *= 2.5 / gaps.min()
    sizes = rng.multinomial(n, np.full(lanes, 1.0 / lanes))
    widths = rng.uniform(0.15, 0.35, size=(lanes, 4))
    parts = [c + rng.normal(size=(k, 4)) * w for c, k, w in zip(centres, sizes, widths, strict=True)]
    return np.concatenate(parts).astype(np.float32)[rng.permutation(n)]


def timed(fn: Callable[[], object]) -> tuple[float, object]:
    start = time.perf_counter()
    out = fn()
    return (time.perf_counter() - start) * 1e3, out


def side_by_side(ref: Callable[[], np.ndarray], ours: Callable[[], np.ndarray], repeats: int) -> dict:
    """Run both alternately (after a warm-up); median ms, speed-up and ARI of their labels."""
    ref_labels, our_labels = ref(), ours()
    ref_ms, our_ms = [], []
    for _ in range(repeats):
        t, ref_labels = timed(ref)
        ref_ms.append(t)
        t, our_labels = timed(ours)
        our_ms.append(t)
    ref_med, our_med = statistics.median(ref_ms), statistics.median(our_ms)
    return {
        "sklearn_ms": round(ref_med, 2),
        "fast_ms": round(our_med, 2),
        "sklearn_min_ms": round(min(ref_ms), 2),
        "fast_min_ms": round(min(our_ms), 2),
        "speedup": round(ref_med / our_med, 1),
        "speedup_of_mins": round(min(ref_ms) / min(our_ms), 1),
        "ari": round(float(adjusted_rand_score(ref_labels, our_labels)), 5),
        "clusters": [int(ref_labels.max()), int(our_labels.max())] if ref_labels.size else [0, 0],
    }


def run(threads: int, shared: Path, repeats: int, large: int, cap: int) -> list[dict]:
    torch.set_num_threads(threads)
    rows = []
    with threadpool_limits(limits=threads):
        for name, embedding, mask in real_cases(shared):

            def ref(e=embedding, m=mask):
                return cluster_lane_pixels(e, m, method="sklearn").instances[m]

            def ours(e=embedding, m=mask):
                return cluster_lane_pixels(e, m, method="fast").instances[m]

            rows.append({"case": name, "points": int(mask.sum()), **side_by_side(ref, ours, repeats)})

        points = synthetic_points(large)
        row = side_by_side(
            lambda: sklearn_mean_shift(points)[0] + 1,
            lambda: mean_shift(points)[0] + 1,
            max(1, repeats // 2),
        )
        rows.append({"case": f"synthetic {large} points", "points": large, **row})

        # Every pixel below the horizon a lane pixel: ours with and without the cap (sklearn: minutes).
        embedding = real_cases(shared)[0][1]
        everything = np.ones(embedding.shape[1:], dtype=bool)
        everything[:HORIZON_ROWS] = False
        full_ms, full = timed(lambda: cluster_lane_pixels(embedding, everything))
        cap_ms, capped = timed(lambda: cluster_lane_pixels(embedding, everything, max_points=cap))
        rows.append(
            {
                "case": f"all {int(everything.sum())} pixels, ours uncapped vs capped at {cap}",
                "points": int(everything.sum()),
                "uncapped_ms": round(full_ms, 1),
                "capped_ms": round(cap_ms, 1),
                "clusters": [full.n_clusters, capped.n_clusters],
                "ari": round(
                    float(adjusted_rand_score(full.instances[everything], capped.instances[everything])), 5
                ),
            }
        )
    return rows


HEADER = (
    f"{'case':<34} {'points':>6} {'sklearn ms':>10} {'ours ms':>8} {'speed-up':>8} {'(mins)':>7} {'ARI':>7} K"
)


def format_row(row: dict) -> str:
    return (
        f"{row['case'][:34]:<34} {row['points']:>6} {row['sklearn_ms']:>10.1f} {row['fast_ms']:>8.2f}"
        f" {row['speedup']:>7.1f}x {row['speedup_of_mins']:>6.1f}x {row['ari']:>7.4f}  {row['clusters']}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--threads", default="1,2", help="comma-separated torch/BLAS thread counts")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--large", type=int, default=30000, help="points in the synthetic case")
    parser.add_argument("--cap", type=int, default=20000, help="max_points for the all-pixels case")
    parser.add_argument("--shared", default=None, help="the shared data folder (default ../shared)")
    parser.add_argument("--json", default=None, help="also write the rows to this JSON file")
    parser.add_argument("--check", action="store_true", help="exit 1 unless every case meets the target")
    args = parser.parse_args(argv)
    shared = shared_dir(args.shared)
    print(f"torch {torch.__version__}, {os.cpu_count()} CPUs, repeats {args.repeats}")
    results, ok = {}, True
    for threads in [int(t) for t in args.threads.split(",")]:
        rows = run(threads, shared, args.repeats, args.large, args.cap)
        results[threads] = rows
        print(f"\n== {threads} thread(s)")
        print(HEADER)
        for row in rows:
            if "speedup" in row:
                met = row["speedup"] >= TARGET_SPEEDUP and row["ari"] >= TARGET_ARI
                ok &= met
                print(format_row(row) + ("" if met else "  MISSED"))
            else:
                print(
                    f"{row['case']}: uncapped {row['uncapped_ms']} ms, capped {row['capped_ms']} ms,"
                    f" clusters {row['clusters']}, ARI {row['ari']}"
                )
    verdict = "met" if ok else "NOT met"
    print(f"\ntarget >= {TARGET_SPEEDUP}x (medians) and ARI >= {TARGET_ARI}: {verdict} in every case")
    print(f"load average during the run: {os.getloadavg()[0]:.2f} (other processes distort timings)")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0 if ok or not args.check else 1


if __name__ == "__main__":
    sys.exit(main())
