"""End-to-end frames/s of the batch job on the real TuSimple clip, against the networks alone.

Both are measured in one run on the same frames: the floor is the two networks' forward passes
(``NetworkRunner._forward``, batches of 4, no clustering) and the job is ``run_job`` on a ROS1 bag of
the clip (decode, pre-processing, forward, clustering, post-processing, fusion, PNG/JPEG encoding,
Parquet/MCAP writing, run.json, report). Two views of the share of wall time that is not network
forward: ``1 - floor / job`` across the two measurements (alternated, medians over ``--repeat``), and,
within the job alone, ``1 - (sum of the job's own ENet + LaneNet forward times) / job wall`` (immune to
the machine's load drifting between the two). Usage: ``python benchmarks/bench_job.py [--repeat 3]``.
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from inference.config import InferenceConfig  # noqa: E402
from inference.runner import NetworkRunner  # noqa: E402
from reports.job_config import JobConfig  # noqa: E402
from reports.parquet_reader import read_scalars  # noqa: E402
from reports.pipeline import run_job  # noqa: E402
from tests.bagmaker import ImageStream, write_ros1_bag  # noqa: E402

CLIP = "frames/tusimple/clip_0601_1494452927854312215"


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
    with tempfile.TemporaryDirectory() as tmp:
        bag = write_ros1_bag(Path(tmp) / "clip.bag", ImageStream("/camera/image_raw", frames, "bgr8"))
        runner._forward(frames[:4])  # warm-up
        results = []
        for r in range(args.repeat):
            t0 = time.perf_counter()
            for i in range(0, len(frames), 4):
                runner._forward(frames[i : i + 4])
            floor = time.perf_counter() - t0
            out = Path(tmp) / f"out{r}"
            t0 = time.perf_counter()
            result = run_job(JobConfig(inputs=(bag,), out_dir=out, inference=inference, progress="quiet"))
            job = time.perf_counter() - t0
            table = read_scalars(out / "frames.parquet").to_pydict()
            stages = {
                k: sum(v) / len(v) for k, v in table.items() if k.startswith("t_") and None not in v
            }
            forward_s = sum(table["t_enet_ms"]) / 1000 + sum(table["t_lanenet_ms"]) / 1000
            results.append(
                {
                    "frames": result.total,
                    "floor_s": round(floor, 2),
                    "job_s": round(job, 2),
                    "floor_fps": round(len(frames) / floor, 2),
                    "job_fps": round(len(frames) / job, 2),
                    "not_forward_share_vs_floor": round(1 - floor / job, 3),
                    "not_forward_share_in_job": round(1 - forward_s / job, 3),
                    "mean_stage_ms": {k: round(v, 1) for k, v in stages.items()},
                }
            )
            print(json.dumps(results[-1]))
        keys = ("floor_fps", "job_fps", "not_forward_share_vs_floor", "not_forward_share_in_job")
        print(json.dumps({f"median_{k}": statistics.median(r[k] for r in results) for k in keys}))


if __name__ == "__main__":
    main()
