"""What ``roadconf export labels`` costs, and what its own boundary tracer costs against OpenCV's.

1. The tracer (``labelling.shapes.mask_shapes``: every region's boundaries along the pixels' edges, the
   exact polygons COCO's tools fill back) against ``cv2.findContours`` (RETR_CCOMP, CHAIN_APPROX_SIMPLE:
   boundaries through the pixel centres, which do not fill back exactly) on the same masks, side by
   side: the demo drive's 45 road pre-labels at 1280x720 (the fused map at C ≥ 0.5), and 20 noisy
   masks (blurred noise thresholded, ~100 regions each, a boundary far longer than a road's).
2. The whole export of the demo drive's 45 frames, COCO and Label Studio, median of ``--repeats``:
   milliseconds a frame (images decoded from the MCAP and written as PNG, pre-labels, files).

The demo job is made first (the README's first command, ``run_batch.py --out DIR``) unless
``--job`` names a finished one.

    python -m benchmarks.bench_label_export [--job out/demo] [--repeats 3] [--json F]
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

import cv2
import numpy as np
import pyarrow.parquet as pq

from labelling import ExportConfig, export_labels
from labelling.prelabels import road_mask
from labelling.selection import parse_selection
from labelling.shapes import mask_shapes

ROOT = Path(__file__).resolve().parents[1]


def _masks(job: Path) -> list[np.ndarray]:
    rows = pq.read_table(job / "frames.parquet", columns=["width", "height", "confidence_png"]).to_pylist()
    out = []
    for r in rows:
        u8 = cv2.imdecode(np.frombuffer(r["confidence_png"], np.uint8), cv2.IMREAD_UNCHANGED)
        out.append(road_mask(u8, (r["width"], r["height"]), 0.5))
    return out


def _noisy(n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    return [cv2.GaussianBlur(rng.random((720, 1280)), (0, 0), 8) > 0.5 for _ in range(n)]


def _per_mask_ms(fn, masks: list[np.ndarray], repeats: int) -> float:
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for m in masks:
            fn(m)
        runs.append((time.perf_counter() - t0) / len(masks) * 1000)
    return statistics.median(runs)


def _opencv(mask: np.ndarray) -> object:
    return cv2.findContours(mask.astype(np.uint8), cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--job", type=Path, help="a finished demo job (made when not given)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        job = args.job
        if job is None:
            job = tmp / "demo"
            command = [sys.executable, str(ROOT / "run_batch.py"), "--out", str(job), "--quiet"]
            subprocess.run(command, check=True)
        result: dict[str, object] = {}
        for name, masks in (("demo_road", _masks(job)), ("noisy", _noisy(20))):
            ours = _per_mask_ms(mask_shapes, masks, args.repeats)
            theirs = _per_mask_ms(_opencv, masks, args.repeats)
            regions = statistics.mean(len(mask_shapes(m)) for m in masks)
            result[name] = {
                "masks": len(masks),
                "regions_mean": round(regions, 1),
                "ours_ms": round(ours, 2),
                "opencv_ms": round(theirs, 2),
                "ratio": round(ours / theirs, 1),
            }
            print(f"{name}: mask_shapes {ours:.2f} ms, findContours {theirs:.2f} ms: {ours / theirs:.1f}x")
        frames = pq.read_metadata(job / "frames.parquet").num_rows
        for fmt in ("coco", "labelstudio"):
            runs = []
            for _ in range(args.repeats):
                out = tmp / f"export_{fmt}"
                shutil.rmtree(out, ignore_errors=True)
                config = ExportConfig(job, out, parse_selection("disagreement"), count=frames, format=fmt)
                t0 = time.perf_counter()
                export_labels(config)
                runs.append(time.perf_counter() - t0)
            per_frame = statistics.median(runs) / frames * 1000
            result[f"export_{fmt}"] = {"frames": frames, "ms_per_frame": round(per_frame, 1)}
            print(f"export {fmt}: {frames} frames, {per_frame:.1f} ms a frame")
        if args.json:
            args.json.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
