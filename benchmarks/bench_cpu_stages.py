"""Throughput of the CPU stages after the networks (post-processing, fusion, PNG/JPEG encoding): in this
process, and in 1 and 2 worker processes (``job.cpu_stages``), side by side in one run.

The records come from the real networks (OpenVINO) on the real TuSimple clip at full size, three times
over (60 frames); each is finished as the job finishes it (``job.frames.fuse_and_encode``) and the
frames/s are timed, with the per-frame lane clustering (done beside the networks) measured apart.
On a GPU host the networks leave ~3 ms of wall time per frame at 300 frames/s, so what matters is
frames/s per core and how it scales with workers. Usage: python -m benchmarks.bench_cpu_stages
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2

from fusion.config import FusionConfig
from fusion.registry import DEFAULT_ALGORITHMS, get_algorithms
from inference import InferenceConfig
from inference.runner import NetworkRunner
from ingest import Frame
from job.cpu_stages import CpuStages
from job.frames import fuse_and_encode, records_of_results
from reports.config import ReportsConfig

ROOT = Path(__file__).resolve().parents[1]

CLIP = "frames/tusimple/clip_0601_1494452927854312215"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    args = ap.parse_args()
    models = args.shared / "models"
    enet, lanenet = models / "enet_cityscapes.pth", models / "lanenet_tusimple.pth"
    config = InferenceConfig(enet_weights=enet, lanenet_weights=lanenet, device="cpu")
    runner = NetworkRunner(config)
    frames = []
    for n in range(1, 21):
        data = (args.shared / CLIP / f"{n}.jpg").read_bytes()
        image = cv2.imread(str(args.shared / CLIP / f"{n}.jpg"))
        frames.append(
            Frame(
                source="clip",
                topic="/cam",
                index=n - 1,
                stamp_ns=n,
                log_time_ns=n,
                encoding="jpeg",
                width=1280,
                height=720,
                image=image,
                jpeg=data,
            )
        )
    results = runner.run_frames(frames)
    cluster_ms = sorted(r.outputs.timings.clustering_ms for r in results if r.outputs)[len(results) // 2]
    records = records_of_results(results, 0.0) * 3
    algorithms, fusion, reports = get_algorithms(DEFAULT_ALGORITHMS), FusionConfig(), ReportsConfig()
    cv2.setNumThreads(1)
    rows = {}
    t0 = time.perf_counter()
    for record in records:
        fuse_and_encode(record, algorithms, fusion, reports)
    rows["in process (1 core)"] = len(records) / (time.perf_counter() - t0)
    for workers in (1, 2):
        stages = CpuStages(algorithms, fusion, reports, workers)
        for record in records[: workers * 2]:  # start the workers (imports) before timing
            stages.submit(record)
        list(stages.ready(wait=True))
        t0 = time.perf_counter()
        done = 0
        for record in records:
            stages.submit(record)
            done += sum(1 for _ in stages.ready())
        done += sum(1 for _ in stages.ready(wait=True))
        rows[f"{workers} worker process(es)"] = done / (time.perf_counter() - t0)
        stages.close()
    out = {name: round(fps, 1) for name, fps in rows.items()}
    out["scaling 1 -> 2 workers"] = round(rows["2 worker process(es)"] / rows["1 worker process(es)"], 2)
    out["lane clustering ms per frame (beside the networks)"] = round(cluster_ms, 2)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
