"""End-to-end frames/s of the batch job on the real TuSimple clip, against the networks alone.

Measured in one run, alternated, on the same frames: the floor is the two networks' forward passes (both
networks' ``Predictor.forward`` at the runner's own batch size, no clustering), and the job is
``run_job`` on ROS1 bags of the clip (decode, pre-processing, forward, clustering, post-processing,
fusion, PNG/JPEG encoding, Parquet/MCAP parts, merge, run.json, report). The job runs on the clip once
(20 frames) and three times over (60 frames): the difference is the steady per-frame cost without the
fixed start-up and report costs, and ``1 - floor / steady`` is the share of a frame's wall time that is
not network forward. Usage: ``python benchmarks/bench_job.py [--repeat 2] [--threads N]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from inference.config import InferenceConfig  # noqa: E402
from inference.runner import NetworkRunner  # noqa: E402
from job import JobConfig, run_job  # noqa: E402
from tests.bagmaker import ImageStream, write_ros1_bag  # noqa: E402

CLIP = "frames/tusimple/clip_0601_1494452927854312215"


def _job_s(bag: Path, out: Path, inference: InferenceConfig) -> float:
    t0 = time.perf_counter()
    run_job(JobConfig(inputs=(bag,), out_dir=out, inference=inference, progress="quiet"))
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args()
    frames = [cv2.imread(str(args.shared / CLIP / f"{i}.jpg")) for i in range(1, 21)]
    models = args.shared / "models"
    inference = InferenceConfig(
        enet_weights=models / "enet_cityscapes.pth",
        lanenet_weights=models / "lanenet_tusimple.pth",
        device="cpu",
        threads=args.threads,
    )
    runner = NetworkRunner(inference)
    batch = runner.batch_size
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        short = write_ros1_bag(Path(tmp) / "clip20.bag", ImageStream("/camera/image_raw", frames, "bgr8"))
        long = write_ros1_bag(Path(tmp) / "clip60.bag", ImageStream("/camera/image_raw", frames * 3, "bgr8"))

        def forward(images: list[np.ndarray]) -> None:
            runner.segmenter.forward(images)
            runner.lane_detector.forward(images)

        forward(frames[:batch])  # warm-up
        for r in range(args.repeat):
            t0 = time.perf_counter()
            for i in range(0, len(frames), batch):
                forward(frames[i : i + batch])
            floor = (time.perf_counter() - t0) / len(frames)
            job20 = _job_s(short, Path(tmp) / f"a{r}", inference)
            job60 = _job_s(long, Path(tmp) / f"b{r}", inference)
            steady = (job60 - job20) / 40
            results.append(
                {
                    "forward_ms_per_frame": round(1000 * floor, 1),
                    "job20_s": round(job20, 2),
                    "job60_s": round(job60, 2),
                    "job60_fps": round(60 / job60, 2),
                    "steady_ms_per_frame": round(1000 * steady, 1),
                    "steady_fps": round(1 / steady, 2),
                    "fixed_s": round(job20 - 20 * steady, 2),
                    "not_forward_share": round(1 - floor / steady, 3),
                }
            )
            print(json.dumps(results[-1]), flush=True)
    keys = ("forward_ms_per_frame", "steady_ms_per_frame", "steady_fps", "job60_fps", "not_forward_share")
    print(json.dumps({f"median_{k}": statistics.median(r[k] for r in results) for k in keys}))


if __name__ == "__main__":
    main()
