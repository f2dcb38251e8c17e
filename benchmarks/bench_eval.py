"""Benchmark: what the evaluation itself costs, against the network it evaluates, in one run.

Two ratios, each measured side by side (alternating, ``--repeats`` times after a warm-up, medians):
- Cityscapes: ``confusion_matrix`` on one full-size 2048x1024 frame (random train ids, 5 % ignored)
  against ``sklearn.metrics.confusion_matrix`` on the same pixels (the usual way), and against ENet's
  forward pass on one 1024x512 frame;
- TuSimple: a frame's ``instances_to_lanes`` + ``bench`` (the real frame 20 of the shared clip, its
  LaneNet instances) against LaneNet's forward pass + clustering on that frame.
The target: each metric below 5 % of its network's time, and ``confusion_matrix`` faster than
sklearn's; ``--check`` makes the exit status say whether both held.

    .venv/bin/python -m benchmarks.bench_eval [--threads 2] [--repeats 5] [--check]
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
from sklearn.metrics import confusion_matrix as sk_confusion_matrix

from evaluation.cityscapes import confusion_matrix
from evaluation.job_lanes import instances_to_lanes
from evaluation.predict import LaneModel, SegmentationModel
from evaluation.tusimple import bench
from evaluation.tusimple_files import read_labels
from inference.config import InferenceConfig

ROOT = Path(__file__).resolve().parents[1]
CLIP = "frames/tusimple/clip_0601_1494452927854312215"
TARGET_SHARE = 0.05


def _median_ms(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(1000.0 * (time.perf_counter() - t0))
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--shared", type=Path, default=Path(os.environ.get("ROADCONF_SHARED", ROOT.parent / "shared"))
    )
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    models = args.shared / "models"
    config = InferenceConfig(
        models / "enet_cityscapes.pth", models / "lanenet_tusimple.pth", device="cpu", threads=args.threads
    )

    rng = np.random.default_rng(0)
    gt = rng.integers(0, 19, (1024, 2048)).astype(np.uint8)
    gt[rng.random(gt.shape) < 0.05] = 255
    pred = rng.integers(0, 19, gt.shape).astype(np.uint8)
    keep = gt != 255
    ours = confusion_matrix(pred, gt)
    theirs = sk_confusion_matrix(gt[keep], pred[keep], labels=list(range(19)))
    assert (ours[:, :19] == theirs).all()

    image = cv2.imread(str(args.shared / CLIP / "20.jpg"))
    seg = SegmentationModel(config)
    lanes_model = LaneModel(config)
    seg.predict([image]), lanes_model.predict([image])  # warm-up
    label = read_labels([args.shared / CLIP / "label.json"])[0]
    instances = lanes_model.predict([image])[0].instances

    def metric_lanes() -> None:
        lanes = instances_to_lanes(instances, (1280, 720), label.h_samples)
        bench(lanes, label.lanes, label.h_samples, 0.0)

    cases = {
        "confusion_matrix 2048x1024": lambda: confusion_matrix(pred, gt),
        "sklearn confusion_matrix 2048x1024": lambda: sk_confusion_matrix(
            gt[keep], pred[keep], labels=list(range(19))
        ),
        "ENet forward 1024x512": lambda: seg.predict([image]),
        "instances_to_lanes + bench": metric_lanes,
        "LaneNet forward + clustering": lambda: lanes_model.predict([image]),
    }
    results: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.repeats):
        for name, fn in cases.items():
            results[name].append(_median_ms(fn, 1))
    ms = {name: statistics.median(values) for name, values in results.items()}
    city_share = ms["confusion_matrix 2048x1024"] / ms["ENet forward 1024x512"]
    lane_share = ms["instances_to_lanes + bench"] / ms["LaneNet forward + clustering"]
    speedup = ms["sklearn confusion_matrix 2048x1024"] / ms["confusion_matrix 2048x1024"]
    report = {
        "threads": args.threads,
        "median_ms": {k: round(v, 2) for k, v in ms.items()},
        "confusion_matrix_speedup_vs_sklearn": round(speedup, 1),
        "cityscapes_metric_share_of_enet": round(city_share, 4),
        "tusimple_metric_share_of_lanenet": round(lane_share, 4),
    }
    print(json.dumps(report, indent=1))
    ok = city_share < TARGET_SHARE and lane_share < TARGET_SHARE and speedup > 1.0
    print("target met" if ok else "target NOT met", file=sys.stderr)
    return 0 if ok or not args.check else 1


if __name__ == "__main__":
    sys.exit(main())
