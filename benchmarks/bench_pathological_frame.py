"""Lane clustering of a frame that is nothing but lane pixels, with the point cap, against a real frame.

The pathological frame: the shared LaneNet with its binary head made to call every pixel a lane (as in
``tests/job_support.all_lanes_checkpoint``), on TuSimple frame 20: 512 x 206 = 105,472 pixels below the
horizon to cluster. The reference, in the same run: the real LaneNet on the same frame (a few thousand
lane pixels). Timed: ``NetworkRunner.cluster_lanes`` (mean shift + assigning every pixel to a mode),
median of ``--repeats``, for the default cap (``InferenceConfig.max_cluster_points``), a smaller cap,
and no cap, with the fast mean shift; scikit-learn's only under the cap (uncapped it takes minutes).

    .venv/bin/python -m benchmarks.bench_pathological_frame [--shared ../shared] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from inference.config import InferenceConfig
from inference.runner import NetworkRunner
from postproc.config import PostprocConfig
from testkit.job_support import all_lanes_checkpoint

ROOT = Path(__file__).resolve().parents[1]

FRAME = "frames/tusimple/clip_0601_1494452927854312215/20.jpg"


def _clustering_ms(runner: NetworkRunner, embedding: np.ndarray, binary: np.ndarray, repeats: int) -> dict:
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = runner.cluster_lanes(embedding, binary)
        times.append(1000 * (time.perf_counter() - t0))
    assert result is not None
    return {"ms": round(statistics.median(times), 1), "lanes": result.n_lanes, "capped": result.capped}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    image = cv2.imread(str(args.shared / FRAME))
    base = InferenceConfig(device="cpu", threads=args.threads)
    default_cap = base.max_cluster_points
    with tempfile.TemporaryDirectory() as tmp:
        lanes = all_lanes_checkpoint(args.shared, Path(tmp))
        real = NetworkRunner(base).run([image])[0]
        bad = NetworkRunner(replace(base, lanenet_weights=lanes)).run([image])[0]
    rows = {}
    horizon = round(PostprocConfig().horizon_fraction * 256)
    pixels = {name: int(o.lanenet_binary[horizon:].sum()) for name, o in (("real", real), ("all lanes", bad))}
    runs = [
        ("real frame, default cap", real, base),
        (f"all lanes, default cap ({default_cap})", bad, base),
        ("all lanes, cap 5000", bad, replace(base, max_cluster_points=5000)),
        ("all lanes, no cap", bad, replace(base, max_cluster_points=None)),
        (f"all lanes, sklearn, default cap ({default_cap})", bad, replace(base, clustering="sklearn")),
    ]
    for name, outputs, config in runs:
        runner = NetworkRunner(config)
        emb = outputs.lanenet_embedding.astype(np.float32)
        rows[name] = _clustering_ms(runner, emb, outputs.lanenet_binary, args.repeats)
    reference = rows["real frame, default cap"]["ms"]
    for row in rows.values():
        row["vs_real_frame"] = round(row["ms"] / reference, 2)
    print(json.dumps({"lane_pixels_below_horizon": pixels, "clustering": rows}, indent=1))


if __name__ == "__main__":
    main()
