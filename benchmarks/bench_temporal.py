"""Flicker with and without lane tracks and the temporal map, and what the robust lanes, the tracks and the
temporal pass cost, in one run.

Real: both 20-frame TuSimple clips at full size through the real checkpoints (OpenVINO), fused with the
paper's lanes and with the robust ones. Per way: frames whose lane count differs from the previous
frame's, line id switches per 100 frames (a line continuing the previous frame's line at the same
place, mean distance over the lower half under 3 % of the width, but with another id: without tracking
a line's id is its place from the left, with tracking its track id), and the map's flicker (mean
|C(t) − C(t−1)|) of C_M against C_T.

Synthetic: a drive of the generator (``--frames``, the demo checkpoints) where LaneNet's input is
blanked on every 10th frame and noised on the one after; ENet sees the clean frame. On those damaged
frames, the road IoU against the generator's exact road mask of C_M > 0.5 and of C_T > 0.5.

Cost: the job at full size on the first clip three times over (60 frames), default settings; its
steady frame time from run.json; against it, the robust lanes' extra time over the paper's per frame,
and the temporal pass (tracks, C_T, its PNG and messages) per frame, re-applied to the job's table.

Usage: python -m benchmarks.bench_temporal [--shared ../shared] [--frames 60]
"""

from __future__ import annotations

import argparse
import itertools
import os
import statistics
import time
from pathlib import Path

import cv2
import numpy as np

from benchmarks.clip_job import clip_job, instance_maps
from fusion import fuse_frame, paper_algorithms
from fusion.config import DEFAULT_FUSION
from fusion.temporal import TemporalState, blend
from inference.config import InferenceConfig
from inference.runner import NetworkRunner
from job.temporal_pass import TemporalPass
from postproc import PostprocConfig, lanenet_lanes
from postproc.tracks import TrackState, curve_distance, track_lines
from reports.config import ReportsConfig

ROOT = Path(__file__).resolve().parents[1]

CLIPS = (
    "frames/tusimple/clip_0601_1494452927854312215",
    "frames/more/tusimple/clip_0601_1494453683523055480",
)
PERIOD_NS = 50_000_000  # 20 frames/s, TuSimple's


def _fused(outputs, method: str):
    config = PostprocConfig(lane_method=method)
    inputs = [{"enet_road": o.enet_road, "lanenet_instances": o.lanenet_instances} for o in outputs]
    return [fuse_frame(i, paper_algorithms(config)) for i in inputs]


def _switches(frames_fits, frames_ids, size) -> int:
    """Lines continuing a line of the previous frame (close curves) under another id."""
    width, height = size
    switches = 0
    frames = list(zip(frames_fits, frames_ids, strict=True))
    for (prev_fits, prev_ids), (fits, ids) in itertools.pairwise(frames):
        for fit, i in zip(fits, ids, strict=True):
            if not prev_fits:
                continue
            d = [curve_distance(fit, p, (width, height)) for p in prev_fits]
            k = int(np.argmin(d))
            switches += d[k] < 0.03 * width and prev_ids[k] != i
    return switches


def _temporal(maps, times, alpha: float):
    state, out = TemporalState(), []
    for m, t in zip(maps, times, strict=True):
        c, state = blend(state, m, t, alpha, DEFAULT_FUSION.temporal_reset_periods)
        out.append(c)
    return out


def _flicker(maps) -> float:
    return float(np.mean([np.abs(a - b).mean() for a, b in itertools.pairwise(maps)]))


def real_flicker(shared: Path) -> None:
    config = InferenceConfig(shared / "models/enet_cityscapes.pth", shared / "models/lanenet_tusimple.pth")
    runner = NetworkRunner(config)
    size = (1280, 720)
    totals: dict[str, list[float]] = {}
    for clip in CLIPS:
        paths = sorted((shared / clip).glob("*.jpg"), key=lambda p: int(p.stem))
        outputs = runner.run([cv2.imread(str(p)) for p in paths])
        for method in ("paper", "robust"):
            fused = _fused(outputs, method)
            fits = [f.fits_at(*size) for f in fused]
            lanes = [f.stats.lanenet_lanes for f in fused]
            changes = sum(a != b for a, b in itertools.pairwise(lanes))
            by_place = [list(range(len(f))) for f in fits]
            state, tracked = TrackState(), []
            for f in fits:
                ids, state = track_lines(state, f, size, PostprocConfig())
                tracked.append(ids)
            maps = [f.confidence for f in fused]
            temporal = _temporal(
                maps, [k * PERIOD_NS for k in range(len(maps))], DEFAULT_FUSION.temporal_alpha
            )
            row = [
                changes,
                _switches(fits, by_place, size),
                _switches(fits, tracked, size),
                _flicker(maps),
                _flicker(temporal),
                len(fits),
            ]
            for key, value in zip(("changes", "place", "track", "cm", "ct", "n"), row, strict=True):
                totals.setdefault(f"{method}.{key}", []).append(value)
    for method in ("paper", "robust"):
        t = {key.split(".")[1]: v for key, v in totals.items() if key.startswith(method)}
        n = sum(t["n"])
        print(
            f"real clips, {method:6s} lanes ({n} frames): lane count changed on {sum(t['changes'])} "
            f"frames; id switches per 100 frames: {100 * sum(t['place']) / n:.1f} by place, "
            f"{100 * sum(t['track']) / n:.1f} with tracks; map flicker C_M "
            f"{statistics.mean(t['cm']):.4f}, C_T {statistics.mean(t['ct']):.4f}"
        )


def synthetic_damage(frames: int) -> None:
    from synthetic import drive_scene, render_frame

    runner = NetworkRunner(InferenceConfig())
    size = (512, 256)
    rendered = [render_frame(drive_scene(11, i), size) for i in range(frames)]
    damaged = {i for i in range(frames) if i % 10 in (4, 5)}
    rng = np.random.default_rng(0)
    lane_inputs = []
    for i, frame in enumerate(rendered):
        image = frame.bgr
        if i in damaged and i % 10 == 4:
            image = np.zeros_like(image)
        elif i in damaged:
            image = np.clip(image + rng.normal(0, 60, image.shape), 0, 255).astype(np.uint8)
        lane_inputs.append(image)
    clean = runner.run([f.bgr for f in rendered])
    noisy = runner.run(lane_inputs)
    maps = []
    for c, n in zip(clean, noisy, strict=True):
        fused = fuse_frame({"enet_road": c.enet_road, "lanenet_instances": n.lanenet_instances})
        maps.append(fused.confidence)
    temporal = _temporal(maps, [k * 66_666_667 for k in range(frames)], DEFAULT_FUSION.temporal_alpha)

    def iou(a: np.ndarray, b: np.ndarray) -> float:
        return float((a & b).sum() / max((a | b).sum(), 1))

    cm, ct = [], []
    for i in sorted(damaged):
        truth = (
            cv2.resize(
                rendered[i].road_mask.astype(np.uint8), maps[i].shape[::-1], interpolation=cv2.INTER_NEAREST
            )
            > 0
        )
        cm.append(iou(maps[i] > 0.5, truth))
        ct.append(iou(temporal[i] > 0.5, truth))
    print(
        f"synthetic drive ({frames} frames, {len(damaged)} with LaneNet's input blanked or noised): "
        f"road IoU on the damaged frames C_M > 0.5: {statistics.mean(cm):.3f}, "
        f"C_T > 0.5: {statistics.mean(ct):.3f}; map flicker C_M {_flicker(maps):.4f}, "
        f"C_T {_flicker(temporal):.4f}"
    )


def cost(shared: Path) -> None:
    frame_ms, table = clip_job(shared)
    instances = instance_maps(table)
    lanes = {"paper": [], "robust": []}
    for _ in range(3):
        for method in lanes:
            config = PostprocConfig(lane_method=method)
            t0 = time.perf_counter()
            for inst in instances:
                lanenet_lanes(inst, config)
            lanes[method].append(1e3 * (time.perf_counter() - t0) / len(instances))
    passes = []
    for _ in range(3):
        temporal = TemporalPass(PostprocConfig(), DEFAULT_FUSION, ReportsConfig())
        t0 = time.perf_counter()
        temporal.apply(table, messages=True)
        passes.append(1e3 * (time.perf_counter() - t0) / table.num_rows)
    extra = statistics.median(lanes["robust"]) - statistics.median(lanes["paper"])
    temporal_ms = statistics.median(passes)
    paper, robust = statistics.median(lanes["paper"]), statistics.median(lanes["robust"])
    print(
        f"cost at 1280x720: steady frame {frame_ms:.1f} ms; robust lanes +{extra:.2f} ms "
        f"(paper {paper:.2f}, robust {robust:.2f}); temporal pass {temporal_ms:.2f} ms; together "
        f"{100 * (extra + temporal_ms) / frame_ms:.1f} % of a frame"
    )


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--shared", type=Path, default=Path(os.environ.get("ROADCONF_SHARED", ROOT.parent / "shared"))
    )
    parser.add_argument("--frames", type=int, default=60)
    args = parser.parse_args()
    real_flicker(args.shared)
    synthetic_damage(args.frames)
    cost(args.shared)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
