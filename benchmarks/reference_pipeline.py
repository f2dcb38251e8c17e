"""The original implementations' per-frame pipeline, the reference of ``bench_speed.py``: one frame at a
time, read with ``cv2.imread``, resized and normalised as each original does, ENet and LaneNet in torch
eager with PyTorch's own pooling and the weights as stored (``reference_models``), argmax, and
scikit-learn's ``MeanShift(bandwidth=1.5, bin_seeding=True)`` on LaneNet's lane pixels below row 50.
Nothing is written. Prints the medians per stage as JSON.

Usage: python -m benchmarks.reference_pipeline FOLDER [--threads 2] [--shared ../shared]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from sklearn.cluster import MeanShift

from benchmarks.reference_models import (
    ReferenceLanes,
    ReferenceSegmentation,
    native_pooling,
    weights_as_stored,
)

ROOT = Path(__file__).resolve().parents[1]

MEAN, STD = np.array([0.485, 0.456, 0.406], np.float32), np.array([0.229, 0.224, 0.225], np.float32)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    enet = ReferenceSegmentation(weights_as_stored(args.shared / "models" / "enet_cityscapes.pth")).eval()
    lanenet = ReferenceLanes(weights_as_stored(args.shared / "models" / "lanenet_tusimple.pth")).eval()
    stages: dict[str, list[float]] = {"enet": [], "lanenet": [], "cluster": []}
    files = sorted(args.folder.glob("*.jpg"), key=lambda p: int(p.stem))
    with torch.no_grad(), native_pooling():
        for path in files:
            image = cv2.imread(str(path))
            t0 = time.perf_counter()
            rgb = cv2.resize(image, (1024, 512))[:, :, ::-1].astype(np.float32) / 255.0
            x = torch.from_numpy(((rgb - MEAN) / STD).transpose(2, 0, 1).copy())[None]
            enet(x).numpy()
            t1 = time.perf_counter()
            bgr = cv2.resize(image, (512, 256)).astype(np.float32) / 127.5 - 1.0
            binary, embedding = lanenet(torch.from_numpy(bgr.transpose(2, 0, 1).copy())[None])
            binary, embedding = binary[0].numpy(), embedding[0].numpy()
            t2 = time.perf_counter()
            binary[:50] = 0
            points = embedding[:, binary == 1].T
            if len(points):
                MeanShift(bandwidth=1.5, bin_seeding=True).fit(points)
            t3 = time.perf_counter()
            for stage, seconds in zip(stages, (t1 - t0, t2 - t1, t3 - t2), strict=True):
                stages[stage].append(1000 * seconds)
    print(json.dumps({"frames": len(files), **{f"{k}_ms": statistics.median(v) for k, v in stages.items()}}))


if __name__ == "__main__":
    main()
