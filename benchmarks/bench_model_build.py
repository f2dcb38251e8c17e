"""How long the first run with a new checkpoint spends building its OpenVINO model (``inference.
model_cache``): each checkpoint converted with torch and saved, in a fresh process with an empty
model cache (``$ROADCONF_CACHE`` a new folder), the demo checkpoints and the real ones, ``--repeats``
times. What the terminal says meanwhile is ``job.build_notice``'s.

    python -m benchmarks.bench_model_build [--shared ../shared] [--repeats 2]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_TIMED = """
import json, sys, time
from inference.model_cache import openvino_model
out = {}
for name, path, arch in json.loads(sys.argv[1]):
    t0 = time.perf_counter()
    openvino_model(path, arch)
    out[name] = round(time.perf_counter() - t0, 2)
print(json.dumps(out))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    checkpoints = [
        ("demo ENet", str(ROOT / "inference/demo_weights/enet_demo.pth"), "enet"),
        ("demo LaneNet", str(ROOT / "inference/demo_weights/lanenet_demo.pth"), "lanenet"),
        ("real ENet", str(args.shared / "models/enet_cityscapes.pth"), "enet"),
        ("real LaneNet", str(args.shared / "models/lanenet_tusimple.pth"), "lanenet"),
    ]
    for n in range(args.repeats):
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "ROADCONF_CACHE": cache}
            done = subprocess.run(
                [sys.executable, "-c", _TIMED, json.dumps(checkpoints)],
                check=True,
                capture_output=True,
                text=True,
                cwd=ROOT,
                env=env,
            )
        times = json.loads(done.stdout)
        print(f"run {n + 1}: " + ", ".join(f"{k} {v:.2f} s" for k, v in times.items()))


if __name__ == "__main__":
    main()
