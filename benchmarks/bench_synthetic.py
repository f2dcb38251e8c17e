"""Benchmark: how fast the synthetic generator makes frames, against loading the same frames from disk.

The reference, measured in the same run on the same frames, is what a training set on disk costs per
sample: ``cv2.imread`` of the frame saved as PNG plus its train-id and lane-instance PNGs. The ratio
render / load says whether generating samples on the fly is affordable (about 1 or below: as cheap as
reading them). Also reported: writing a drive (render + Bayer mosaic + ROS1 serialisation + LZ4) per
frame at the bag's size, and the parts of one 1280x720 render. OpenCV's threads are set with
``--threads`` (numpy's element-wise work is single-threaded anyway).

    .venv/bin/python -m benchmarks.bench_synthetic [--frames 12] [--threads 1] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import cv2

from synthetic import random_scene, render_frame, write_drive

SIZES = ((512, 256), (1024, 512), (1280, 720))


def _ms(seconds: list[float]) -> dict[str, float]:
    return {"median_ms": 1000 * statistics.median(seconds), "min_ms": 1000 * min(seconds)}


def bench_size(size: tuple[int, int], frames: int, folder: Path) -> dict:
    """Render ``frames`` random scenes at ``size``, then load them back from PNGs, alternating."""
    params = [random_scene(1000 + i) for i in range(frames)]
    render_frame(params[0], size)  # warm caches (textures, grids)
    render_s, load_s = [], []
    for i, p in enumerate(params):
        t0 = time.perf_counter()
        frame = render_frame(p, size)
        render_s.append(time.perf_counter() - t0)
        names = [folder / f"{i}_{kind}.png" for kind in ("image", "trainIds", "lanes")]
        for name, image in zip(names, (frame.bgr, frame.class_map, frame.lane_instances), strict=True):
            cv2.imwrite(str(name), image)
        t0 = time.perf_counter()
        for name in names:
            cv2.imread(str(name), cv2.IMREAD_UNCHANGED)
        load_s.append(time.perf_counter() - t0)
    render, load = _ms(render_s), _ms(load_s)
    return {
        "size": f"{size[0]}x{size[1]}",
        "render": render,
        "load_png": load,
        "ratio_render_over_load": render["median_ms"] / load["median_ms"],
        "frames_per_s": 1000 / render["median_ms"],
    }


def bench_bag(frames: int, folder: Path) -> dict:
    """Per-frame cost of ``write_drive`` at 1280x720 against rendering the same frames alone."""
    from synthetic import drive_scene

    size = (1280, 720)
    t0 = time.perf_counter()
    for i in range(frames):
        render_frame(drive_scene(5, i), size)
    render_s = (time.perf_counter() - t0) / frames
    t0 = time.perf_counter()
    write_drive(folder / "drive.bag", frames, 5, size)
    write_s = (time.perf_counter() - t0) / frames
    return {"render_ms": 1000 * render_s, "write_drive_ms": 1000 * write_s, "ratio": write_s / render_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--threads", type=int, default=1, help="OpenCV threads (default 1)")
    parser.add_argument("--json", help="also write the results here")
    args = parser.parse_args()
    cv2.setNumThreads(args.threads)
    results: dict = {"threads": args.threads, "frames": args.frames, "sizes": []}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for size in SIZES:
            row = bench_size(size, args.frames, folder)
            results["sizes"].append(row)
            render, load = row["render"], row["load_png"]
            print(
                f"{row['size']:>9}: render {render['median_ms']:7.1f} ms (min {render['min_ms']:.1f}), "
                f"load 3 PNGs {load['median_ms']:6.1f} ms, ratio {row['ratio_render_over_load']:5.2f}, "
                f"{row['frames_per_s']:5.1f} frames/s",
                flush=True,
            )
        bag = bench_bag(max(4, args.frames // 2), folder)
        results["bag"] = bag
        print(
            f"write_drive 1280x720: {bag['write_drive_ms']:.1f} ms/frame, "
            f"render alone {bag['render_ms']:.1f} ms (x{bag['ratio']:.2f})"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
