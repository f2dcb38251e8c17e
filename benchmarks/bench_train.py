"""Time per training step of ENet and LaneNet, against the bare network step as the reference.

The reference, measured side by side in the same run, is one Adam step of the same module on a
random batch of the same shape with a trivial loss (``mean(logits**2)``): what the network itself
costs. Ours is ``training``'s whole step: building the batch (loading, affine warp, colour
jitter / dimming), normalising it as the runner does, the real losses (weighted cross-entropy; dice
+ discriminative), backward and Adam. The ratio is the loop's overhead over the network. Both run
as ``train`` runs (deterministic algorithms, subnormals flushed), at the demo's settings (256x128
input, batch 8; ENet on 128x128 crops) on generated scenes, with 1 and with 2 CPU threads (on a
machine shared with other jobs, 2 threads can be far slower than 1).

Usage: .venv/bin/python -m benchmarks.bench_train [--steps 8] [--threads 1 2] [--json F]
The machine is shared: the load average before and after is printed; don't run it repeatedly.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import torch

from inference.models import build_model
from training.batches import StepBatches
from training.demo import NETWORK_SIZE, RENDER_SIZE, TRAIN_SEED0, demo_configs
from training.loop import _Run, deterministic
from training.synthetic_data import SyntheticLanes, SyntheticSegmentation, render_pool
from training.tasks import make_task

ROOT = Path(__file__).resolve().parents[1]


def median_ms(times: list[float]) -> float:
    return 1000.0 * statistics.median(times)


def bare_step_times(meta, shape: tuple[int, ...], steps: int) -> list[float]:
    """One Adam step of the bare network on a random batch, ``steps`` times (after one warm-up)."""
    torch.manual_seed(0)
    model = build_model(meta).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4)
    x = torch.randn(shape)
    times = []
    for i in range(steps + 1):
        t0 = time.perf_counter()
        out = model(x)
        loss = sum(o.square().mean() for o in out) if isinstance(out, tuple) else out.square().mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if i:
            times.append(time.perf_counter() - t0)
    return times


def train_step_times(config, source, steps: int) -> tuple[list[float], list[float]]:
    """(batch-building times, whole-step times) of ``training``'s step, ``steps`` times."""
    run = _Run(config, source, torch.device("cpu"))
    batches = StepBatches(source, config)
    run.model.train()
    build, whole = [], []
    for step in range(steps + 1):
        t0 = time.perf_counter()
        batch = batches[step]
        t1 = time.perf_counter()
        run.one_step(batch)
        if step:
            build.append(t1 - t0)
            whole.append(time.perf_counter() - t0)
    return build, whole


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=8)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    print(f"load average before: {os.getloadavg()}")
    pool = render_pool(24, TRAIN_SEED0, RENDER_SIZE, NETWORK_SIZE)
    results = []
    # both measured as train() runs: deterministic algorithms, subnormals flushed
    with tempfile.TemporaryDirectory() as tmp, deterministic(torch.device("cpu"), True):
        for threads in args.threads:
            torch.set_num_threads(threads)
            enet_cfg, lane_cfg = demo_configs(Path(tmp) / str(threads), 1000, 1000, threads, 0, False)
            for config, source in ((enet_cfg, SyntheticSegmentation(pool)), (lane_cfg, SyntheticLanes(pool))):
                side = config.crop_max if config.task == "enet" else None
                width, height = (side, side) if side else config.network_size
                meta = make_task(config, source).meta
                reference = bare_step_times(meta, (config.batch_size, 3, height, width), args.steps)
                build, whole = train_step_times(config, source, args.steps)
                row = {
                    "task": config.task,
                    "threads": threads,
                    "batch": [config.batch_size, 3, height, width],
                    "bare_step_ms": round(median_ms(reference), 1),
                    "train_step_ms": round(median_ms(whole), 1),
                    "batch_build_ms": round(median_ms(build), 1),
                    "ratio": round(median_ms(whole) / median_ms(reference), 3),
                }
                results.append(row)
                print(
                    f"{row['task']:8s} threads={threads} batch {row['batch']}: bare network step "
                    f"{row['bare_step_ms']} ms, training step {row['train_step_ms']} ms "
                    f"(of which the batch {row['batch_build_ms']} ms): ratio {row['ratio']}"
                )
    print(f"load average after: {os.getloadavg()}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
