"""Time per frame of post-processing + fusion at the default sizes, against a reference in the same run.

The batch job needs this stage to cost little next to the networks (~100-400 ms a frame on CPU). The
reference is a cost every frame pays anyway: resizing a 1280×720 BGR frame to ENet's 1024×512 and
normalising it to float32, timed in the same run so the ratio holds under whatever load the machine has.

Inputs are the real network outputs in ../shared/models/expected/ (or $ROADCONF_SHARED), plus a
synthetic worst case (a speckled road mask with hundreds of blobs and 10 lane lines).

    .venv/bin/python -m benchmarks.bench_fusion [--repeats 30] [--threads 1]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from fusion import FusionConfig, confidence_map, fuse_frame
from postproc import PostprocConfig, enet_regions, lanenet_lanes, road_mask

FRAMES = ("clip_0601_1494452927854312215_20", "aveiro_street")


def shared_dir() -> Path:
    env = os.environ.get("ROADCONF_SHARED")
    path = Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared"
    if not path.is_dir():
        raise SystemExit(f"shared data not found at {path}; set ROADCONF_SHARED")
    return path


def real_case(shared: Path, frame: str) -> tuple[np.ndarray, np.ndarray]:
    folder = shared / "models" / "expected"
    trainids = cv2.imread(str(folder / f"{frame}.enet_1024x512_trainids.png"), cv2.IMREAD_UNCHANGED)
    instances = cv2.imread(str(folder / f"{frame}.lanenet_512x256_instances.png"), cv2.IMREAD_UNCHANGED)
    return road_mask(trainids), instances


def worst_case(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A speckled road (hundreds of components) and 10 slanted, fragmented lane lines."""
    rng = np.random.default_rng(seed)
    road = rng.random((512, 1024)) < 0.5
    road[300:, 100:900] = True
    instances = np.zeros((256, 512), np.uint8)
    rows = np.arange(50, 256)
    for k in range(10):
        xs = (30 + 50 * k + (rows - 50) * (k - 4.5) * 0.02).astype(int)
        for dx in range(4):
            instances[rows, xs + dx] = k + 1
    instances[rng.random(instances.shape) < 0.01] = 0
    return road, instances


def median_ms(call: Callable[[], object], repeats: int) -> float:
    call()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--threads", type=int, default=1, help="OpenCV threads (1: one per batch worker)")
    args = parser.parse_args()
    cv2.setNumThreads(args.threads)

    post, fuse_cfg = PostprocConfig(), FusionConfig()
    camera = np.random.default_rng(1).integers(0, 256, (720, 1280, 3), dtype=np.uint8)
    mean = np.array([0.485, 0.456, 0.406], np.float32) * 255
    std = np.array([0.229, 0.224, 0.225], np.float32) * 255

    def reference() -> np.ndarray:
        resized = cv2.resize(camera, (1024, 512), interpolation=cv2.INTER_LINEAR)
        return (resized[..., ::-1].astype(np.float32) - mean) / std

    ref_ms = median_ms(reference, args.repeats)
    cases = {name: real_case(shared_dir(), name) for name in FRAMES}
    cases["synthetic worst case"] = worst_case()

    print(f"OpenCV threads: {args.threads}; repeats: {args.repeats} (median)")
    print(f"reference (resize 1280x720 -> 1024x512 + normalise): {ref_ms:.2f} ms")
    print(f"{'case (ms)':34} {'enet post':>9} {'lane post':>9} {'fusion':>7} {'total':>7} {'/ ref':>6}")
    for name, (road, instances) in cases.items():
        regions = enet_regions(road, post)
        lanes = lanenet_lanes(instances, post)
        reps = {"enet": regions, "lanenet": lanes.regions()}
        t_enet = median_ms(lambda road=road: enet_regions(road, post), args.repeats)
        t_lane = median_ms(lambda instances=instances: lanenet_lanes(instances, post), args.repeats)
        t_fuse = median_ms(lambda reps=reps: confidence_map(reps, fuse_cfg), args.repeats)
        total = median_ms(
            lambda road=road, instances=instances: fuse_frame(road, instances, post, fuse_cfg), args.repeats
        )
        label = f"{name[:22]} ({len(regions)}r/{len(lanes.lines)}l)"
        print(f"{label:34} {t_enet:9.2f} {t_lane:9.2f} {t_fuse:7.2f} {total:7.2f} {total / ref_ms:6.2f}")


if __name__ == "__main__":
    main()
