"""Decode throughput of the ingest stage, against a naive reference in the same run.

Three recordings are written from the real 1280x720 TuSimple clip in ``../shared`` (into a temporary
folder, deleted afterwards): a ROS1 bag of ``bayer_rggb8`` frames, a ROS1 bag of ``bgr8`` frames and
a ROS2 mcap bag of JPEG ``CompressedImage`` messages. Each is read in a fresh process pinned to one
CPU core (OpenCV on one thread), three ways:

- ``frames``: ``Drive.frames()``, decoding in the calling thread;
- ``batches``: ``Drive.batches()``, decoding in the background thread (same core);
- ``reference``: rosbags' ``AnyReader`` + ``deserialize`` + rosbags-image ``message_to_cvimage(msg,
  "bgr8")`` per message, the plain path of the libraries.

It prints frames/s (best of ``--repeat`` interleaved runs: the machine is shared), the ratio to the
reference and the peak RSS of each process (and its growth over the process after imports). The
bags are in the page cache (just written, then read once), so the figures are decode cost, not disk
speed.

    .venv/bin/python -m benchmarks.bench_ingest [--frames 300] [--bgr-frames 150]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from testkit.peak_memory import status_kb

ROOT = Path(__file__).resolve().parents[1]


def _shared() -> Path:
    env = os.environ.get("ROADCONF_SHARED")
    path = Path(env) if env else ROOT.parent / "shared"
    if not path.is_dir():
        sys.exit(f"error: {path} (real frames) is not there; set ROADCONF_SHARED")
    return path


def _child(mode: str, path: str) -> None:
    """Read every frame of one bag one way; print a JSON line of what it took."""
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    import cv2

    cv2.setNumThreads(1)
    from ingest import IngestConfig, open_drive

    if mode == "reference":
        from rosbags.highlevel import AnyReader
        from rosbags.image import message_to_cvimage
        from rosbags.typesys import Stores, get_typestore
    base = status_kb("VmRSS")
    count = 0
    start = time.perf_counter()
    if mode == "reference":
        with AnyReader([Path(path)], default_typestore=get_typestore(Stores.LATEST)) as reader:
            for conn, _, raw in reader.messages():
                image = message_to_cvimage(reader.deserialize(raw, conn.msgtype), "bgr8")
                count += image.shape[0] > 0
    else:
        with open_drive([path], IngestConfig(prefetch_batches=2)) as drive:
            if mode == "frames":
                for frame in drive.frames():
                    count += frame.ok
            else:
                for batch in drive.batches():
                    count += sum(frame.ok for frame in batch)
    seconds = time.perf_counter() - start
    peak = status_kb("VmHWM")
    print(json.dumps({"frames": count, "seconds": seconds, "peak_kb": peak, "base_kb": base}))


MODES = ("frames", "batches", "reference")


def _write_bags(folder: Path, frames: int, bgr_frames: int) -> dict[str, Path]:
    from testkit.bagmaker import ImageStream, tusimple_clip, write_ros1_bag, write_ros2_bag

    clip = tusimple_clip(_shared())
    assert clip[0].shape == (720, 1280, 3)

    def cycle(n: int) -> list:
        return [clip[i % len(clip)] for i in range(n)]

    return {
        "ROS1 bayer_rggb8 1280x720": write_ros1_bag(
            folder / "bayer.bag", ImageStream("/top_right_camera/image_raw", cycle(frames), "bayer_rggb8")
        ),
        "ROS1 bgr8 1280x720": write_ros1_bag(
            folder / "bgr8.bag", ImageStream("/top_right_camera/image_rect_color", cycle(bgr_frames), "bgr8")
        ),
        "ROS2 mcap JPEG 1280x720": write_ros2_bag(
            folder / "jpeg",
            ImageStream("/camera/image/compressed", cycle(frames), "jpeg", quality=90),
            storage="mcap",
        ),
    }


def _run(mode: str, path: Path) -> dict:
    out = subprocess.run(
        [sys.executable, __file__, "--child", mode, str(path)], capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _warm(path: Path) -> None:
    for file in [path] if path.is_file() else sorted(path.iterdir()):
        with file.open("rb") as bio:
            while bio.read(1 << 24):
                pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300, help="frames of the Bayer and JPEG bags")
    parser.add_argument("--bgr-frames", type=int, default=150, help="frames of the bgr8 bag (2.7 MB each)")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each mode; the fastest counts")
    parser.add_argument("--child", nargs=2, metavar=("MODE", "BAG"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        _child(*args.child)
        return
    cpu = Path("/proc/cpuinfo").read_text().split("model name")[1].split("\n")[0].strip(": \t")
    print(f"one core of {os.cpu_count()} ({cpu}), python {sys.version.split()[0]}")
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_ingest_") as tmp:
        bags = _write_bags(Path(tmp), args.frames, args.bgr_frames)
        for name, path in bags.items():
            _warm(path)
            size = sum(f.stat().st_size for f in ([path] if path.is_file() else path.iterdir()))
            runs: dict[str, list[dict]] = {mode: [] for mode in MODES}
            for _ in range(args.repeat):  # interleaved, best of each: the machine is shared
                for mode in MODES:
                    runs[mode].append(_run(mode, path))
            results = {}
            for mode, tries in runs.items():
                best = min(tries, key=lambda r: r["seconds"])
                results[mode] = {**best, "peak_kb": max(r["peak_kb"] for r in tries)}
            rows.append((name, size, results))
    header = (
        f"{'recording':28} {'frames':>6} {'MB':>6} | {'mode':9} {'fps':>7} {'x ref':>6} "
        f"{'peak RSS MB':>11} {'growth MB':>9}"
    )
    print(header)
    print("-" * len(header))
    for name, size, results in rows:
        ref_fps = results["reference"]["frames"] / results["reference"]["seconds"]
        for mode, r in results.items():
            fps = r["frames"] / r["seconds"]
            print(
                f"{name:28} {r['frames']:6d} {size / 1e6:6.0f} | {mode:9} {fps:7.1f} {fps / ref_fps:6.2f} "
                f"{r['peak_kb'] / 1024:11.0f} {(r['peak_kb'] - r['base_kb']) / 1024:9.0f}"
            )


if __name__ == "__main__":
    main()
