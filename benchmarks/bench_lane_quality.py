"""Lanes on real roads, the paper's method against the robust one, side by side on the same frames.

LaneNet (the real checkpoint) runs once on both 20-frame TuSimple clips, the ten 512x288
TuSimple frames and the two CULane frames in ``../shared``; each lane method then post-processes the
same instance maps. Per method:

- TuSimple accuracy / FP / FN (``eval tusimple``'s own lanes, no run-time rule) on the clips' labelled
  frame 20 and on the ten 512x288 frames (pixel threshold scaled by 0.4, as their labels are);
- CULane precision / recall / F1 (``eval culane``'s rules) on its two frames;
- the job's lanes (``lanenet_lanes`` on the job's two networks' outputs, ENet's road judging the robust
  method's outer lanes), on these frames and the three Aveiro frames: lanes per frame, frames over
  the lane limit (``--max-lanes``), and the lanes the robust method kept out as off the road;
- on the clips, in frame order: id switches per 100 frames among lines seen in five or more consecutive
  frames (a line is followed from frame to frame when its curve stays within 3 % of the width of one
  line of the frame before; a switch is such a continuation under another track id), and lane-count
  changes between consecutive frames, of the frame's count and of ``lanes_held`` (the hysteresis);
- the cost at 1280x720: the job run over clip A three times (60 frames, default settings) gives the
  steady frame time from run.json; against it, ``lanenet_lanes`` (robust) and the tracks with the held
  count, per frame, on the job's own instance maps, alternating with the paper's lanes (medians of
  five passes).

Usage: python -m benchmarks.bench_lane_quality [--shared ../shared] [--skip-cost]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import statistics
import time
from pathlib import Path

import cv2
import numpy as np

from benchmarks.clip_job import clip_job, instance_maps
from evaluation.config import EvaluationConfig
from evaluation.culane import CulaneCounts, score_frame
from evaluation.culane_files import read_lanes
from evaluation.culane_run import instances_to_culane
from evaluation.job_lanes import instances_to_lanes
from evaluation.predict import LaneModel
from evaluation.tusimple import TusimplePrediction, score_predictions
from evaluation.tusimple_files import read_labels
from inference.config import InferenceConfig
from inference.runner import NetworkRunner
from postproc import PostprocConfig, lanenet_lanes
from postproc.lane_count import CountState, hold_count
from postproc.tracks import TrackState, curve_distance, track_lines

ROOT = Path(__file__).resolve().parents[1]

CLIPS = (
    "frames/tusimple/clip_0601_1494452927854312215",
    "frames/more/tusimple/clip_0601_1494453683523055480",
)
SMALL = "frames/more/tusimple/small_512x288"
CULANE = "frames/more/culane"
AVEIRO = ("frames/aveiro/aveiro_street.jpg", "frames/more/aveiro")
METHODS = ("paper", "robust")


def _frames(shared: Path) -> dict[str, list[Path]]:
    clips = {
        f"clip{i}": sorted((shared / c).glob("*.jpg"), key=lambda p: int(p.stem)) for i, c in enumerate(CLIPS)
    }
    small = [
        shared / SMALL / json.loads(line)["raw_file"]
        for line in (shared / SMALL / "label_data.json").read_text().splitlines()
        if line.strip()
    ]
    aveiro = [shared / AVEIRO[0], *sorted((shared / AVEIRO[1]).glob("*.jpg"))]
    return {**clips, "small": small, "culane": sorted((shared / CULANE).glob("*.jpg")), "aveiro": aveiro}


def _tusimple(maps, sizes, names, label_file: Path, method: str, pixel_thresh: float) -> tuple:
    """TuSimple's scores of the labelled frames among ``names`` (their labels' ``raw_file``)."""
    labels = read_labels([label_file])
    by_name = {name: (m, size) for name, m, size in zip(names, maps, sizes, strict=True)}
    postproc = PostprocConfig(lane_method=method)
    config = EvaluationConfig(postproc=postproc, max_run_time_ms=None, pixel_thresh=pixel_thresh)
    predictions = []
    for label in labels:
        inst, size = by_name[label.raw_file]
        lanes = instances_to_lanes(inst, size, label.h_samples, config)
        predictions.append(TusimplePrediction(label.raw_file, tuple(map(tuple, lanes)), 1.0))
    score = score_predictions(predictions, labels, config)
    return score.accuracy, score.fp, score.fn, len(labels)


def _continuations(frames_fits, size) -> list[list[int | None]]:
    """For each frame, each line: the index of the line of the frame before it continues, or None."""
    out: list[list[int | None]] = [[None] * len(frames_fits[0])] if frames_fits else []
    for before, now in itertools.pairwise(frames_fits):
        links: list[int | None] = []
        for fit in now:
            d = [curve_distance(fit, p, size) for p in before]
            k = int(np.argmin(d)) if d else -1
            links.append(k if d and d[k] < 0.03 * size[0] else None)
        out.append(links)
    return out


def _switches(frames_fits, frames_ids, size, min_run: int = 5) -> int:
    """Id switches among lines followed over at least ``min_run`` consecutive frames."""
    links = _continuations(frames_fits, size)
    chains: list[list[tuple[int, int]]] = []
    where: dict[tuple[int, int], int] = {}
    for t, frame_links in enumerate(links):
        for i, k in enumerate(frame_links):
            if k is not None and (t - 1, k) in where:
                chain = where[(t - 1, k)]
                chains[chain].append((t, i))
            else:
                chain = len(chains)
                chains.append([(t, i)])
            where[(t, i)] = chain
    count = 0
    for chain in chains:
        if len(chain) >= min_run:
            ids = [frames_ids[t][i] for t, i in chain]
            count += sum(a != b for a, b in itertools.pairwise(ids))
    return count


def _clip_stats(outputs, method: str) -> dict[str, float]:
    config = PostprocConfig(lane_method=method)
    size = (1280, 720)
    state, counts_state = TrackState(), CountState()
    fits_per_frame, ids_per_frame, counts, held = [], [], [], []
    for inst, road in outputs:
        result = lanenet_lanes(inst, config, road)
        fits = [f.scaled(size[0] / inst.shape[1], size[1] / inst.shape[0]) for f in result.fits]
        ids, state = track_lines(state, fits, size, config)
        value, counts_state = hold_count(counts_state, len(result.polygons), config.track_max_missed + 1)
        fits_per_frame.append(fits)
        ids_per_frame.append(ids)
        counts.append(len(result.polygons))
        held.append(value)
    return {
        "switches": _switches(fits_per_frame, ids_per_frame, size),
        "ids": len({i for ids in ids_per_frame for i in ids}),
        "changes": sum(a != b for a, b in itertools.pairwise(counts)),
        "held_changes": sum(a != b for a, b in itertools.pairwise(held)),
        "frames": len(outputs),
    }


def quality(shared: Path, model: LaneModel, runner: NetworkRunner) -> None:
    frames = _frames(shared)
    images = {name: [cv2.imread(str(p)) for p in paths] for name, paths in frames.items()}
    sizes = {name: [image.shape[1::-1] for image in group] for name, group in images.items()}
    scored = [name for name in images if name != "aveiro"]  # the Aveiro frames have no lane labels
    maps = {name: [out.instances for out in model.predict(images[name])] for name in scored}
    job = {}  # what the job's lanes are made of: both networks' outputs
    for name, group in images.items():
        job[name] = [(out.lanenet_instances, out.enet_road) for out in runner.run(group)]
    names = {"small": [p.relative_to(shared / SMALL).as_posix() for p in frames["small"]]}
    for i, clip in enumerate(CLIPS):  # a clip's label names its frame 20; the other frames have none
        labelled = json.loads((shared / clip / "label.json").read_text())["raw_file"]
        names[f"clip{i}"] = [labelled if p.stem == "20" else str(p) for p in frames[f"clip{i}"]]
    for method in METHODS:
        print(f"== {method}")
        for i, clip in enumerate(CLIPS):
            key = f"clip{i}"
            label_file = shared / clip / "label.json"
            acc, fp, fn, _ = _tusimple(maps[key], sizes[key], names[key], label_file, method, 20.0)
            print(f"TuSimple {Path(clip).name} (frame 20): accuracy {acc:.4f} FP {fp:.4f} FN {fn:.4f}")
        label_file = shared / SMALL / "label_data.json"
        acc, fp, fn, n = _tusimple(maps["small"], sizes["small"], names["small"], label_file, method, 8.0)
        print(f"TuSimple 512x288 ({n} frames, 8 px): accuracy {acc:.4f} FP {fp:.4f} FN {fn:.4f}")
        config = EvaluationConfig(postproc=PostprocConfig(lane_method=method))
        total = CulaneCounts()
        for inst, path, size in zip(maps["culane"], frames["culane"], sizes["culane"], strict=True):
            counts, _ = score_frame(
                instances_to_culane(inst, size, config), read_lanes(path.with_suffix(".lines.txt")), size
            )
            total = total + counts
        print(
            f"CULane ({len(frames['culane'])} frames): precision {total.precision:.4f} "
            f"recall {total.recall:.4f} F1 {total.f1:.4f} (TP {total.tp}, FP {total.fp}, FN {total.fn})"
        )
        post = PostprocConfig(lane_method=method, max_lanes=3)  # the paper's limit, as its figures have it
        for name in ("clip0", "clip1", "small", "aveiro"):
            lanes = [len(lanenet_lanes(inst, post, road).polygons) for inst, road in job[name]]
            unjudged = [len(lanenet_lanes(inst, post).polygons) for inst, _ in job[name]]
            over = sum(n > post.max_lanes for n in lanes)
            print(
                f"{name}: {statistics.mean(lanes):.2f} lanes/frame, {over} of {len(lanes)} frames over the "
                f"lane limit ({post.max_lanes}); {sum(unjudged) - sum(lanes)} of {sum(unjudged)} lanes off "
                "the road kept out"
            )
        stats = [_clip_stats(job[f"clip{i}"], method) for i in range(len(CLIPS))]
        frames_n = sum(s["frames"] for s in stats)
        switches = sum(s["switches"] for s in stats)
        print(
            f"clips: {switches} id switches = {100 * switches / frames_n:.2f} per 100 frames "
            f"(track ids {', '.join(str(s['ids']) for s in stats)}); lane count changed on "
            f"{sum(s['changes'] for s in stats)} of {frames_n - len(stats)} consecutive pairs, "
            f"lanes_held on {sum(s['held_changes'] for s in stats)}"
        )


def cost(shared: Path) -> None:
    frame_ms, table = clip_job(shared)
    instances = instance_maps(table)
    roads = [png > 0 for png in instance_maps(table, "enet_road_png")]  # a 1-bit PNG reads back as 0/255
    config, paper = PostprocConfig(), PostprocConfig(lane_method="paper")
    lanes_ms, paper_ms, tracks_ms = [], [], []
    for _ in range(5):  # the two methods alternate, so that the machine's noise falls on both
        t0 = time.perf_counter()
        for inst in instances:
            lanenet_lanes(inst, paper)
        t1 = time.perf_counter()
        results = [lanenet_lanes(inst, config, road) for inst, road in zip(instances, roads, strict=True)]
        t2 = time.perf_counter()
        state, counts = TrackState(), CountState()
        for inst, result in zip(instances, results, strict=True):
            fits = [f.scaled(1280 / inst.shape[1], 720 / inst.shape[0]) for f in result.fits]
            _, state = track_lines(state, fits, (1280, 720), config)
            _, counts = hold_count(counts, len(result.polygons), config.track_max_missed + 1)
        t3 = time.perf_counter()
        paper_ms.append(1e3 * (t1 - t0) / len(instances))
        lanes_ms.append(1e3 * (t2 - t1) / len(instances))
        tracks_ms.append(1e3 * (t3 - t2) / len(instances))
    lanes, tracks, base = (statistics.median(v) for v in (lanes_ms, tracks_ms, paper_ms))
    print(
        f"cost at 1280x720: steady frame {frame_ms:.1f} ms; robust lanes {lanes:.2f} ms (the paper's "
        f"{base:.2f}), tracks and held count {tracks:.3f} ms: together "
        f"{100 * (lanes + tracks) / frame_ms:.1f} % of a frame, "
        f"{100 * (lanes - base + tracks) / frame_ms:.1f} % beyond the paper's lanes"
    )


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--shared", type=Path, default=Path(os.environ.get("ROADCONF_SHARED", ROOT.parent / "shared"))
    )
    parser.add_argument("--skip-cost", action="store_true")
    args = parser.parse_args()
    models = args.shared / "models"
    config = InferenceConfig(
        enet_weights=models / "enet_cityscapes.pth",
        lanenet_weights=models / "lanenet_tusimple.pth",
        device="cpu",
    )
    runner = NetworkRunner(config)
    try:
        quality(args.shared, LaneModel(config), runner)
    finally:
        runner.close()
    if not args.skip_cost:
        cost(args.shared)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
