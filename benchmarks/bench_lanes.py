"""The robust lane method against the paper's, side by side on the same real frames, in one run.

LaneNet (the real checkpoint, OpenVINO) runs once on every real TuSimple and Aveiro frame in
``../shared``; both lane methods then post-process the same instance maps. Printed per method:
TuSimple accuracy / FP / FN over the 8 labelled frames, frames whose lanes overlap, frames with an
ego lane, lanes per frame, frames whose lane count differs from the previous frame of the same clip,
and the median milliseconds of ``lanenet_lanes`` (alternating the two methods, after a warm-up), with
the robust method's extra time as a share of a full-size frame's wall time (``--frame-ms``, the
steady frame time measured by ``bench_speed.py``).

Usage: python -m benchmarks.bench_lanes [--shared ../shared] [--repeats 5] [--frame-ms 160]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from evaluation.config import EvaluationConfig
from evaluation.job_lanes import instances_to_lanes
from evaluation.predict import LaneModel
from evaluation.tusimple import TusimplePrediction, score_predictions
from evaluation.tusimple_files import read_labels
from inference.config import InferenceConfig
from postproc import PostprocConfig, lanenet_lanes

ROOT = Path(__file__).resolve().parents[1]

CLIPS = (
    "frames/tusimple/clip_0601_1494452927854312215",
    "frames/more/tusimple/clip_0601_1494453683523055480",
)
METHODS = ("paper", "robust")


def _labelled(shared: Path) -> tuple[list, list[Path]]:
    lines, paths = [], []
    for clip in CLIPS:
        lines.append((shared / clip / "label.json").read_text().strip())
        paths.append(shared / clip / "20.jpg")
    train = shared / "frames/tusimple/train_examples"
    for line in (train / "labels.json").read_text().splitlines():
        lines.append(line)
        paths.append(train / json.loads(line)["maybeshewill_image"])
    with tempfile.TemporaryDirectory() as tmp:
        file = Path(tmp) / "labels.json"
        file.write_text("\n".join(lines) + "\n")
        return read_labels([file]), paths


def _lanes(instances: np.ndarray, label, config: EvaluationConfig) -> tuple:
    return tuple(map(tuple, instances_to_lanes(instances, (1280, 720), label.h_samples, config)))


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    shared = Path(os.environ.get("ROADCONF_SHARED", ROOT.parent / "shared"))
    parser.add_argument("--shared", type=Path, default=shared)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--frame-ms", type=float, default=160.0)
    args = parser.parse_args()
    weights = args.shared / "models/lanenet_tusimple.pth"
    model = LaneModel(InferenceConfig(lanenet_weights=weights, device="cpu"))

    labels, label_paths = _labelled(args.shared)
    label_maps = [out.instances for out in model.predict([cv2.imread(str(p)) for p in label_paths])]
    for method in METHODS:
        config = EvaluationConfig(postproc=PostprocConfig(lane_method=method), max_run_time_ms=None)
        predictions = [
            TusimplePrediction(label.raw_file, _lanes(m, label, config), 1.0)
            for label, m in zip(labels, label_maps, strict=True)
        ]
        score = score_predictions(predictions, labels, config)
        print(
            f"TuSimple {method:6s} over {len(labels)} frames: accuracy {score.accuracy:.4f} "
            f"FP {score.fp:.4f} FN {score.fn:.4f}"
        )

    clips = [sorted((args.shared / c).glob("*.jpg"), key=lambda p: int(p.stem)) for c in CLIPS]
    aveiro = sorted(p for p in (args.shared / "frames").rglob("aveiro*/*") if p.suffix in (".jpg", ".png"))
    groups = [*clips, aveiro]
    maps = [[out.instances for out in model.predict([cv2.imread(str(p)) for p in group])] for group in groups]
    flat = [m for group in maps for m in group]
    for method in METHODS:
        config = PostprocConfig(lane_method=method)
        overlaps = egos = lanes_total = changes = 0
        for group in maps:
            previous = None
            for inst in group:
                result = lanenet_lanes(inst, config)
                total = sum(p.mask.astype(np.int32) for p in result.polygons)
                overlaps += int(np.any(np.asarray(total) > 1))
                egos += result.ego is not None
                lanes_total += len(result.polygons)
                if group is not maps[-1] and previous is not None:
                    changes += len(result.polygons) != previous
                previous = len(result.polygons)
        clip_frames = sum(len(g) for g in maps[:-1]) - len(maps[:-1])
        print(
            f"{method:6s}: {len(flat)} frames, overlapping lanes on {overlaps}, ego lane on {egos}, "
            f"{lanes_total / len(flat):.2f} lanes/frame, lane count changed on {changes} of "
            f"{clip_frames} consecutive clip frames"
        )

    times: dict[str, list[float]] = {m: [] for m in METHODS}
    for inst in flat[:3]:
        for method in METHODS:
            lanenet_lanes(inst, PostprocConfig(lane_method=method))
    for _ in range(args.repeats):
        for method in METHODS:
            config = PostprocConfig(lane_method=method)
            t0 = time.perf_counter()
            for inst in flat:
                lanenet_lanes(inst, config)
            times[method].append(1e3 * (time.perf_counter() - t0) / len(flat))
    paper, robust = (statistics.median(times[m]) for m in METHODS)
    print(
        f"lanenet_lanes median ms/frame: paper {paper:.2f}, robust {robust:.2f} "
        f"(x{robust / paper:.2f}); robust's extra {robust - paper:.2f} ms = "
        f"{100 * (robust - paper) / args.frame_ms:.1f} % of a {args.frame_ms:.0f} ms frame"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
