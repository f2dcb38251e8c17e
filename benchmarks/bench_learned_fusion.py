"""The learned fusion rule (issue 41): what it costs a frame, and whether it beats the paper's rule.

- **Cost**: the real TuSimple clip (20 frames at 1280x720) through ``run_batch.py`` with the real
  checkpoints; each frame's ENet and LaneNet regions made again from its stored masks; then the map
  (``fusion.confidence.confidence_layers``, at the job's 512x256) under ``solidity`` and under
  ``learned`` (a rule file of those algorithms, its coefficients arbitrary: they do not change the
  cost), the two alternating, ``--repeats`` times a frame. The target: at most 5 ms a frame on top.
- **Cross-validated figures**: three synthetic drives (``roadconf synth``, 45 frames at 1280x720,
  seeds 7, 11 and 13) run with the demo checkpoints, and ``roadconf train fusion`` on the three jobs
  against their truth: three groups (the drives), three folds, each fold's learned rule against
  solidity and uniform on its held-out drive. Then the one real labelled road frame here (Cityscapes,
  256x128) with the real checkpoints: a single frame cannot be cross-validated, which the command says.

    python -m benchmarks.bench_learned_fusion [--shared ../shared] [--repeats 30] [--json F]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from evaluation.road_maps import MapMaker
from fusion.confidence import confidence_layers
from fusion.learned_rule import algorithm_entry, sealed
from fusion.map_features import feature_names
from reports.parquet_reader import iter_masks
from reports.run_json import read_run_json

ROOT = Path(__file__).resolve().parents[1]
SEEDS = (7, 11, 13)


def _roadconf(*args: object) -> subprocess.CompletedProcess:
    command = [str(Path(sys.executable).with_name("roadconf")), *map(str, args)]
    return subprocess.run(command, check=True, cwd=ROOT, capture_output=True, text=True)


def _job(inputs: list[Path], out: Path, *flags: str) -> Path:
    command = [sys.executable, str(ROOT / "run_batch.py"), *map(str, inputs), "--out", str(out), "--quiet"]
    subprocess.run([*command, *flags], check=True, cwd=ROOT)
    return out


def _cost(shared: Path, tmp: Path, repeats: int) -> dict[str, float]:
    from benchmarks.clip_job import clip_folder

    weights = ["--enet-weights", str(shared / "models/enet_cityscapes.pth")]
    weights += ["--lanenet-weights", str(shared / "models/lanenet_tusimple.pth")]
    frames = clip_folder(shared, tmp / "clip", 1)
    job = _job([frames], tmp / "clip_job", *weights)
    run = read_run_json(job / "run.json")
    maker = MapMaker(run, job, (), recompute=True)
    algorithms = [algorithm_entry(a) for a in run["algorithms"]]
    names = [a["name"] for a in algorithms]
    rng = np.random.default_rng(0)
    body = {
        "model": {
            "type": "logistic",
            "coefficients": rng.normal(size=len(feature_names(names))).tolist(),
            "intercept": -1.0,
        },
        "features": feature_names(names),
        "algorithms": algorithms,
    }
    rule_file = tmp / "rule.json"
    rule_file.write_text(json.dumps(sealed(body)))
    paper = maker.fusion
    learned = replace(paper, rule="learned", model=rule_file)
    regions = [maker.detections(m, None) for m in iter_masks(job / "frames.parquet") if m.ok]
    confidence_layers(regions[0], learned)  # the rule file read once
    times: dict[str, list[float]] = {"solidity": [], "learned": []}
    for frame in regions:
        for _ in range(repeats):
            for name, config in (("solidity", paper), ("learned", learned)):
                t0 = time.perf_counter()
                confidence_layers(frame, config)
                times[name].append(time.perf_counter() - t0)
    solid, learn = (1000 * statistics.median(times[k]) for k in ("solidity", "learned"))
    return {
        "frames": len(regions),
        "solidity_ms": round(solid, 3),
        "learned_ms": round(learn, 3),
        "on_top_ms": round(learn - solid, 3),
    }


def _cross_validated(shared: Path, tmp: Path) -> dict[str, object]:
    jobs = []
    for seed in SEEDS:
        bag = tmp / f"drive_{seed}.bag"
        _roadconf(
            "synth",
            bag,
            "--frames",
            "45",
            "--seed",
            seed,
            "--size",
            "1280x720",
            "--truth",
            tmp / f"drive_{seed}_truth",
        )
        jobs.append(_job([bag], tmp / f"job_{seed}"))
    rule = tmp / "synthetic_rule.json"
    done = _roadconf("train", "fusion", *jobs, "--format", "synthetic", "--out", rule)
    print(done.stdout)
    cv = json.loads(rule.read_text())["cross_validation"]
    city = shared / "frames/cityscapes"
    weights = ["--enet-weights", str(shared / "models/enet_cityscapes.pth")]
    weights += ["--lanenet-weights", str(shared / "models/lanenet_tusimple.pth")]
    city_job = _job([city / "leftImg8bit/val/frankfurt"], tmp / "city_job", *weights)
    command = [str(Path(sys.executable).with_name("roadconf")), "train", "fusion", str(city_job)]
    command += ["--format", "cityscapes"]
    command += ["--labels", str(city / "gtFine"), "--out", str(tmp / "city_rule.json")]
    city_done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    said = (city_done.stdout + city_done.stderr).strip().splitlines()
    print("\n".join(said))
    return {
        "synthetic": {"grouping": cv["grouping"], "folds": cv["folds"], "all_folds": cv["all_folds"]},
        "cityscapes": {"exit": city_done.returncode, "said": said[-1] if said else ""},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        cost = _cost(args.shared, tmp, args.repeats)
        print(
            f"cost over {cost['frames']} frames: solidity {cost['solidity_ms']:.3f} ms, learned "
            f"{cost['learned_ms']:.3f} ms a frame: {cost['on_top_ms']:+.3f} ms on top (target at most 5)"
        )
        figures = _cross_validated(args.shared, tmp)
    if args.json:
        args.json.write_text(json.dumps({"cost": cost, **figures}, indent=1) + "\n")


if __name__ == "__main__":
    main()
