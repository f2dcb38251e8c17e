"""The classical ego-lane detector on the real labelled frames, with the real networks, in one run.

The networks (the real checkpoints, ``NetworkRunner`` on the CPU) run once on each of the 18
labelled real TuSimple frames in ``../shared`` (both test clips' frame 20, the 6 training examples,
the 10 small 512×288 training frames). Printed, per frame and over all:

(a) the IoU of the classical ego lane with the labels' ego lane (at the frame's size; "-" for no
    lane), of LaneNet's ego lane (``LanenetLanes``' ``Detection.ego`` region, the default robust lane
    method) with the labels' one, and of the classical ego lane with LaneNet's (at the map's size);
(b) the fusion of three algorithms (ENet, LaneNet, classical) against the paper's two: whether the
    frame has a map (``stats.has_map``), and the confidence map's mean inside and outside the labels'
    ego lane (the label polygon drawn at the map's 512×256);
(c) the detector's median milliseconds per 1280×720 frame (every call on the full-size frames,
    ``--repeats`` times over, after a warm-up) against the networks' steady cost per frame
    (``NetworkRunner.run`` on the same frames, after a warm-up run), as a ratio, both in this run.

Usage: python -m benchmarks.bench_classical [--shared ../shared] [--repeats 10]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import cv2
import numpy as np

from evaluation.tusimple_ego import ego_lane_polygon, mask_iou, polygon_mask
from fusion import DEFAULT_FUSION, EnetRoad, LanenetLanes, fuse_frame, to_output
from fusion.classical_lanes import ClassicalEgoLane
from fusion.registry import DEFAULT_ALGORITHMS, get_algorithms
from inference.config import InferenceConfig
from inference.runner import NetworkRunner
from testkit.tusimple_labelled import labelled_frames

ROOT = Path(__file__).resolve().parents[1]

FULL_SIZE = (720, 1280)


def _cpu() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return "unknown CPU"


def _at(mask: np.ndarray, width: int, height: int) -> np.ndarray:
    return to_output(mask, (width, height))


def _iou(value: float | None) -> str:
    return "    -" if value is None else f"{value:5.2f}"


def _mean(values: list[float | None]) -> tuple[float, int]:
    found = [v for v in values if v is not None]
    return (float(np.mean(found)) if found else float("nan")), len(found)


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    shared = Path(os.environ.get("ROADCONF_SHARED", ROOT.parent / "shared"))
    parser.add_argument("--shared", type=Path, default=shared)
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()

    frames = labelled_frames(args.shared)
    images = [cv2.imread(str(f.image)) for f in frames]
    runner = NetworkRunner(
        InferenceConfig(
            enet_weights=args.shared / "models/enet_cityscapes.pth",
            lanenet_weights=args.shared / "models/lanenet_tusimple.pth",
            device="cpu",
        )
    )
    full = [image for image in images if image.shape[:2] == FULL_SIZE]
    outputs = runner.run(images)  # also the warm-up of the timing below
    network_runs = []
    for _ in range(2):
        start = time.perf_counter()
        runner.run(full)
        network_runs.append(1e3 * (time.perf_counter() - start) / len(full))
    network_ms = min(network_runs)
    device, batch = runner.device, runner.batch_size
    runner.close()

    classical, lanenet = ClassicalEgoLane(), LanenetLanes()
    map_w, map_h = DEFAULT_FUSION.output_size
    three_algorithms = [EnetRoad(), LanenetLanes(), classical]
    sums: dict[str, list[float | None]] = {"c_label": [], "l_label": [], "c_l": []}
    maps: dict[int, list[tuple[bool, float, float]]] = {2: [], 3: []}
    print(f"{'frame':44s} {'size':>9s}  cls/lbl lnet/lbl cls/lnet | map2 map3 | in2   out2  in3   out3")
    for frame, image, out in zip(frames, images, outputs, strict=True):
        height, width = image.shape[:2]
        inputs = {"enet_road": out.enet_road, "lanenet_instances": out.lanenet_instances, "image": image}
        polygon = ego_lane_polygon(frame.label.lanes, frame.label.h_samples, width, height)
        truth = polygon_mask(polygon, width, height)
        truth_map = polygon_mask(polygon, map_w, map_h, (map_w / width, map_h / height))
        mine = classical.detect(inputs)
        theirs = lanenet.detect(inputs)
        mine_mask = mine.regions[0].mask if mine.regions else None
        their_mask = theirs.regions[theirs.ego].mask if theirs.ego is not None else None
        c_label = None if mine_mask is None else mask_iou(_at(mine_mask, width, height), truth)
        l_label = None if their_mask is None else mask_iou(_at(their_mask, width, height), truth)
        c_l = None
        if mine_mask is not None and their_mask is not None:
            c_l = mask_iou(_at(mine_mask, map_w, map_h), _at(their_mask, map_w, map_h))
        for key, value in (("c_label", c_label), ("l_label", l_label), ("c_l", c_l)):
            sums[key].append(value)
        cells = []
        for n, algorithms in ((2, get_algorithms(DEFAULT_ALGORITHMS)), (3, three_algorithms)):
            fused = fuse_frame(inputs, algorithms)
            cell = (
                fused.stats.has_map,
                float(fused.confidence[truth_map].mean()),
                float(fused.confidence[~truth_map].mean()),
            )
            maps[n].append(cell)
            cells.append(cell)
        name = str(frame.image.relative_to(args.shared / "frames"))
        name = name if len(name) <= 44 else "…" + name[-43:]
        print(
            f"{name:44s} {width:4d}x{height:<4d}  {_iou(c_label)}   {_iou(l_label)}   {_iou(c_l)}  |"
            f" {'yes' if cells[0][0] else 'no':>4s} {'yes' if cells[1][0] else 'no':>4s} |"
            f" {cells[0][1]:.3f} {cells[0][2]:.3f} {cells[1][1]:.3f} {cells[1][2]:.3f}"
        )

    n_frames = len(frames)
    print()
    for key, what, where in (
        ("c_label", "classical ego lane vs the labels' ego lane", "the classical detector finds one on"),
        ("l_label", "LaneNet's ego lane vs the labels' ego lane", "LaneNet finds one on"),
        ("c_l", "classical ego lane vs LaneNet's ego lane", "both find one on"),
    ):
        mean, count = _mean(sums[key])
        print(f"(a) {what}: mean IoU {mean:.3f} over the {count} of {n_frames} frames {where}")
    both = [
        (c, lab)
        for c, lab in zip(sums["c_label"], sums["l_label"], strict=True)
        if c is not None and lab is not None
    ]
    if both:
        mine_mean, their_mean = np.mean([c for c, _ in both]), np.mean([lab for _, lab in both])
        print(
            f"    on the {len(both)} frames where both find one: classical {mine_mean:.3f}, "
            f"LaneNet {their_mean:.3f}"
        )
    for n in (2, 3):
        has = sum(h for h, _, _ in maps[n])
        inside = np.mean([i for _, i, _ in maps[n]])
        outside = np.mean([o for _, _, o in maps[n]])
        print(
            f"(b) N = {n}: a map on {has} of {n_frames} frames; confidence mean inside the labels' ego lane "
            f"{inside:.3f}, outside {outside:.3f} (contrast {inside - outside:+.3f})"
        )

    for image in full[:2]:
        classical.detect({"image": image})
    times = []
    for _ in range(args.repeats):
        for image in full:
            start = time.perf_counter()
            classical.detect({"image": image})
            times.append(1e3 * (time.perf_counter() - start))
    median = statistics.median(times)
    print(
        f"(c) classical detector: median {median:.2f} ms per 1280x720 frame ({len(times)} calls on "
        f"{len(full)} frames; min {min(times):.2f}, max {max(times):.2f}); networks (NetworkRunner.run, "
        f"{device}, batch {batch}, best of {len(network_runs)} runs): {network_ms:.1f} ms per frame; "
        f"ratio {median / network_ms:.3f} ({100 * median / (network_ms + median):.1f} % of networks "
        "+ classical)"
    )
    print(f"CPU: {_cpu()}, {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
