"""Forward time per frame of ENet (1024x512) and LaneNet (512x256): eager and torch.compile, batch 1 and 4.

The reference, measured side by side in the same run, is the original implementations' recipe on
the same modules and weights: ``MaxPool2d(return_indices)`` + ``MaxUnpool2d``, ``argmax`` over the
logits, and LaneNet's weights exactly as stored (its 17,328 subnormal values kept). Ours is what
``NetworkRunner`` runs: exportable index pooling + scatter unpooling, ``max(dim=1).indices``, and
subnormal weights zeroed at load. The issue quotes the originals at 360-460 ms (ENet) and 130 ms
(LaneNet) eager on this 2-core machine. Also reported: the runner's per-frame stage times on real
frames, and the lane clustering (fast mean shift vs sklearn) on the expected embeddings.

Usage: .venv/bin/python -m benchmarks.bench_networks [--threads 2] [--repeats 5] [--no-compile] [--json F]
The machine is shared: the load average before and after is printed; don't run it repeatedly.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import torch

from benchmarks.reference_models import (
    ReferenceLanes,
    ReferenceSegmentation,
    native_pooling,
    weights_as_stored,
)
from inference.checkpoints import load_model
from inference.config import InferenceConfig, shared_models_dir
from inference.meanshift import cluster_lane_pixels
from inference.preprocess import preprocess
from inference.runner import NetworkRunner
from inference.torch_runtime import LaneHead, SegmentationHead

ROOT = Path(__file__).resolve().parents[1]

FRAMES = (
    "frames/aveiro/aveiro_street.jpg",
    "frames/tusimple/clip_0601_1494452927854312215/20.jpg",
    "frames/more/aveiro/aveiro_roundabout_a.jpg",
    "frames/more/tusimple/clip_0601_1494453683523055480/20.jpg",
)
EXPECTED = ("aveiro_street", "clip_0601_1494452927854312215_20")
ORIGINAL_MS = {"enet": "360-460", "lanenet": "130"}


def timed(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """(first call ms, median ms of ``repeats`` further calls)."""
    t0 = time.perf_counter()
    fn()
    first = 1000 * (time.perf_counter() - t0)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(1000 * (time.perf_counter() - t0))
    return first, statistics.median(times)


def bench_network(name: str, path: Path, images: list[np.ndarray], args: argparse.Namespace) -> list[dict]:
    loaded = load_model(path)
    wrap_ours = SegmentationHead if name == "enet" else LaneHead
    wrap_ref = ReferenceSegmentation if name == "enet" else ReferenceLanes
    ours = wrap_ours(loaded.model).eval()
    reference = wrap_ref(weights_as_stored(path)).eval()
    compiled = torch.compile(wrap_ours(loaded.model).eval(), dynamic=False) if args.compile else None
    rows = []
    for batch in args.batches:
        x = preprocess((images * batch)[:batch], loaded.meta.preprocessing)
        with torch.inference_mode():
            _, ours_ms = timed(lambda x=x: ours(x), args.repeats)
            with native_pooling():
                _, ref_ms = timed(lambda x=x: reference(x), args.repeats)
            row = {
                "network": name,
                "size": "x".join(map(str, loaded.meta.preprocessing.input_size)),
                "batch": batch,
                "reference_eager_ms": ref_ms / batch,
                "eager_ms": ours_ms / batch,
            }
            if compiled is not None:
                compile_ms, comp_ms = timed(lambda x=x: compiled(x), args.repeats)
                a, b = ours(x), compiled(x)
                a, b = (a[0], b[0]) if isinstance(a, tuple) else (a, b)
                row["compile_s"] = compile_ms / 1000
                row["compiled_ms"] = comp_ms / batch
                row["compiled_agreement"] = float((a == b).float().mean())
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def bench_runner(models: Path, images: list[np.ndarray], args: argparse.Namespace) -> dict[str, float]:
    config = InferenceConfig(
        enet_weights=models / "enet_cityscapes.pth",
        lanenet_weights=models / "lanenet_tusimple.pth",
        device="cpu",
        threads=args.threads,
    )
    runner = NetworkRunner(config)
    runner.run(images[:4])  # warm-up
    stages: dict[str, list[float]] = {}
    for _ in range(max(2, args.repeats // 2)):
        t0 = time.perf_counter()
        outs = runner.run(images[:4])
        stages.setdefault("total", []).append(1000 * (time.perf_counter() - t0) / len(outs))
        for out in outs:
            for key, value in out.timings_ms.items():
                stages.setdefault(key, []).append(value)
    return {key: statistics.median(values) for key, values in stages.items()}


def bench_clustering(models: Path, repeats: int) -> list[dict]:
    rows = []
    for name in EXPECTED:
        stem = models / "expected" / f"{name}.lanenet_512x256"
        embedding = np.load(f"{stem}_embedding_f16.npy").astype(np.float32)
        mask = cv2.imread(f"{stem}_binary.png", cv2.IMREAD_UNCHANGED) == 1
        mask[:50] = False
        row: dict[str, float | str] = {"frame": name, "lane_pixels": int(mask.sum())}
        for method in ("sklearn", "fast"):
            _, ms = timed(lambda m=method, e=embedding, k=mask: cluster_lane_pixels(e, k, method=m), repeats)
            row[f"{method}_ms"] = ms
        row["speedup"] = float(row["sklearn_ms"]) / float(row["fast_ms"])
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


TABLE_HEADER = (
    f"{'network':8} {'size':9} {'batch':>5} {'reference':>10} {'eager':>8} {'ratio':>6} "
    f"{'compiled':>9} {'ratio':>6} {'compile s':>9}   original (issue)"
)


def table_row(r: dict) -> str:
    """One line of the summary: ratios are reference / ours (above 1 = ours faster)."""
    ref, eager = r["reference_eager_ms"], r["eager_ms"]
    line = f"{r['network']:8} {r['size']:9} {r['batch']:5d} {ref:10.1f} {eager:8.1f} {ref / eager:5.2f}x "
    if "compiled_ms" in r:
        ratio = r["reference_eager_ms"] / r["compiled_ms"]
        line += f"{r['compiled_ms']:9.1f} {ratio:5.2f}x {r['compile_s']:9.1f}"
    else:
        line += " " * 27
    return line + f"   {ORIGINAL_MS[r['network']]} ms"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--batches", type=int, nargs="+", default=[1, 4])
    p.add_argument("--no-compile", dest="compile", action="store_false")
    p.add_argument("--json", type=Path, help="also write the figures here")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    models = shared_models_dir()
    shared = models.parent
    images = [cv2.imread(str(shared / f)) for f in FRAMES]
    load_before = os.getloadavg()
    print(f"torch {torch.__version__}, {args.threads} threads, load average {load_before}", flush=True)
    rows = bench_network("enet", models / "enet_cityscapes.pth", images, args)
    rows += bench_network("lanenet", models / "lanenet_tusimple.pth", images, args)
    runner = bench_runner(models, images, args)
    print("runner, eager, default batch size, ms per frame:", json.dumps(runner), flush=True)
    clustering = bench_clustering(models, max(3, args.repeats))
    load_after = os.getloadavg()

    print(f"\nms per frame, {args.threads} threads, load average {load_before[0]:.2f} -> {load_after[0]:.2f}")
    print(TABLE_HEADER)
    for r in rows:
        print(table_row(r))
    for c in clustering:
        print(
            f"clustering {c['frame']}: {c['lane_pixels']} px, sklearn {c['sklearn_ms']:.1f} ms, "
            f"fast {c['fast_ms']:.1f} ms, {c['speedup']:.0f}x"
        )
    if args.json:
        figures = {"networks": rows, "runner": runner, "clustering": clustering, "threads": args.threads}
        args.json.write_text(json.dumps({**figures, "load": [load_before, load_after]}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
