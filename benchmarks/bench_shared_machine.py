"""Jobs sharing one machine, as fleet workers do: as many one-thread jobs as the process may use cores,
all at once, against the same jobs one after another, side by side in one run.

Each job is the 60-frame TuSimple clip (the real clip three times over, 1280x720) through
``run_batch.py --threads 1`` with the real checkpoints and a warm model cache (one job is run first
to build it). The figure is the speed-up of running them at once: the one-after-another wall over the
at-once wall, ideally the number of jobs: 0.89-0.95x on two cores while OpenVINO pinned each
process's stream to the same first core, 1.21-1.41x since (``benchmarks/RESULTS.md``).

Usage: python -m benchmarks.bench_shared_machine [--shared ../shared] [--jobs N] [--rounds 2] [--json F]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.clip_job import clip_folder

ROOT = Path(__file__).resolve().parents[1]


def _command(folder: Path, out: Path, shared: Path) -> list[str]:
    return [
        sys.executable,
        str(ROOT / "run_batch.py"),
        str(folder),
        "--out",
        str(out),
        "--quiet",
        "--threads",
        "1",
        "--enet-weights",
        str(shared / "models" / "enet_cityscapes.pth"),
        "--lanenet-weights",
        str(shared / "models" / "lanenet_tusimple.pth"),
    ]


def _wall(commands: list[list[str]], at_once: bool, logs: Path) -> float:
    """Seconds for all the commands, started together or one after another."""
    t0 = time.perf_counter()
    running = []
    for i, command in enumerate(commands):
        with (logs / f"job{i}.err").open("w") as err:
            running.append(subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=err))
        if not at_once:
            running[-1].wait()
    codes = [p.wait() for p in running]
    wall = time.perf_counter() - t0
    for i, code in enumerate(codes):
        if code != 0:
            raise SystemExit(f"job {i} failed: {(logs / f'job{i}.err').read_text()[-2000:]}")
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--jobs", type=int, default=len(os.sched_getaffinity(0)))
    ap.add_argument("--rounds", type=int, default=2, help="one after another, then at once, this often")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = clip_folder(args.shared, Path(tmp) / "clip")
        outs = [Path(tmp) / f"out{i}" for i in range(args.jobs)]
        commands = [_command(folder, out, args.shared) for out in outs]
        _wall(commands[:1], False, Path(tmp))  # the model cache built, if it was not
        walls: dict[str, list[float]] = {"one_after_another_s": [], "at_once_s": []}
        for _ in range(args.rounds):
            for key, at_once in (("one_after_another_s", False), ("at_once_s", True)):
                for out in outs:
                    shutil.rmtree(out, ignore_errors=True)
                walls[key].append(round(_wall(commands, at_once, Path(tmp)), 2))
    results = {
        "jobs": args.jobs,
        "threads_per_job": 1,
        "frames_per_job": 60,
        **walls,
        "speed_up_at_once": round(
            statistics.median(walls["one_after_another_s"]) / statistics.median(walls["at_once_s"]), 2
        ),
    }
    print(json.dumps(results, indent=1))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
