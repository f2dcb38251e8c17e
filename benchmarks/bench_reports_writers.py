"""What writing the outputs costs per frame, against the network forward it should hide behind, in one run.

Records are built from the real TuSimple clip frames (1280×720) and the real ENet/LaneNet outputs in
../shared/models/expected (as the reports tests build them). Measured, each as a median ms per frame:

- ``encode floor``: the JPEG of the frame, the four Parquet PNGs and the colour-mapped confidence PNG,
  the encoding no writer of these formats can avoid;
- ``writers``: ``ParquetFramesWriter.write`` + ``McapAnnotatedWriter.write``, including row-group flushes and
  closing, amortised (synchronous, one thread);
- ``reference``: one ENet forward at its default 1024×512 input on ``--threads`` torch threads (random
  weights: the same cost as the real ones). LaneNet's forward comes on top in the real job, so the
  shares below are upper bounds.

Then the overlap: ``--frames`` iterations of (ENet forward, then hand the record to the outputs) with
``DriveOutputs`` writing synchronously and on its writer thread, and the forwards alone, interleaved.
In each loop the share of wall time that is not network forward is (wall - sum of its forwards) / wall;
the issue's budget for everything besides the networks is 15 %. The forwards' slowdown against the
forwards-only loop shows what the writer thread takes from the network when both share the cores.

    .venv/bin/python -m benchmarks.bench_reports_writers [--frames 12] [--threads 1]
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

from reports.config import ReportsConfig
from reports.image_codec import colorize_confidence, confidence_to_u8, encode_jpeg, encode_png
from reports.mcap_writer import McapAnnotatedWriter
from reports.outputs import DriveOutputs
from reports.parquet_writer import ParquetFramesWriter
from reports.row import png_row
from testkit.recordmaker import clip_drive

ROOT = Path(__file__).resolve().parents[1]


def shared_dir() -> Path | None:
    env = os.environ.get("ROADCONF_SHARED")
    path = Path(env) if env else ROOT.parent / "shared"
    return path if path.is_dir() else None


def network() -> tuple[str, torch.nn.Module]:
    try:
        from inference.enet import enet

        return "ENet (inference.enet), 1×3×512×1024", enet()
    except ImportError:  # inference not there: a conv stack of similar cost stands in
        layers = [torch.nn.Conv2d(3, 16, 3, 2, 1), torch.nn.ReLU()]
        layers += [torch.nn.Conv2d(16, 16, 3, 1, 1), torch.nn.ReLU()] * 6
        return "stand-in conv stack (inference.enet not importable)", torch.nn.Sequential(*layers).eval()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=12, help="frames per overlap variant (default 12)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads for the forward (default 1)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    shared = shared_dir()
    if shared is None:
        raise SystemExit("../shared not found (set ROADCONF_SHARED)")
    config = ReportsConfig()
    records = [r for r in clip_drive(shared) if r.ok and r.width == 1280]
    drive = [records[i % len(records)] for i in range(max(args.frames, 40))]

    encode = []
    for rec in drive:
        t = time.perf_counter()
        encode_jpeg(rec.image, config.jpeg_quality)
        png_row(rec, config.png_compression)  # the four Parquet PNGs, as the writer encodes them
        picture = colorize_confidence(confidence_to_u8(rec.confidence), config.confidence_colormap)
        encode_png(picture, config.png_compression)  # the MCAP's T/confidence
        encode.append((time.perf_counter() - t) * 1000)

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        with (
            ParquetFramesWriter(Path(tmp) / "f.parquet", config) as pw,
            McapAnnotatedWriter(Path(tmp) / "a.mcap", config) as mw,
        ):
            for rec in drive:
                pw.write(rec)
                mw.write(rec)
        writers_ms = (time.perf_counter() - t0) * 1000 / len(drive)
        parquet_mb = (Path(tmp) / "f.parquet").stat().st_size / len(drive) / 1e6
        mcap_mb = (Path(tmp) / "a.mcap").stat().st_size / len(drive) / 1e6

    name, net = network()
    x = torch.randn(1, 3, 512, 1024)
    with torch.inference_mode():
        net(x)  # warm-up

        def timed_forward(forwards: list[float]) -> None:
            t = time.perf_counter()
            net(x)
            forwards.append(time.perf_counter() - t)

        def run(n: int, mode: str) -> tuple[float, list[float]]:
            """Wall seconds of n iterations and each iteration's forward seconds."""
            forwards: list[float] = []
            with tempfile.TemporaryDirectory() as tmp:
                t = time.perf_counter()
                if mode == "forwards":
                    for _ in range(n):
                        timed_forward(forwards)
                else:
                    with DriveOutputs(tmp, config, background=mode == "background") as out:
                        for i in range(n):
                            timed_forward(forwards)
                            out.write(drive[i % len(drive)])
                return time.perf_counter() - t, forwards

        n = args.frames
        walls: dict[str, float] = {"forwards": 0.0, "sync": 0.0, "background": 0.0}
        fwd: dict[str, list[float]] = {k: [] for k in walls}
        for _ in range(2):  # interleaved, so drift in machine load hits every variant alike
            for mode in walls:
                w, f = run(n, mode)
                walls[mode] += w
                fwd[mode] += f
    ref_ms = statistics.median(fwd["forwards"]) * 1000

    def share_not_forward(mode: str) -> float:
        """Within the variant's own loop: wall time not spent in the forward, as a share of its wall."""
        return round((walls[mode] - sum(fwd[mode])) / walls[mode], 4)

    def forward_slowdown(mode: str) -> float:
        return round(statistics.median(fwd[mode]) / statistics.median(fwd["forwards"]), 3)

    result = {
        "frames": len(drive),
        "torch_threads": args.threads,
        "reference": name,
        "encode_floor_ms": round(statistics.median(encode), 2),
        "writers_ms": round(writers_ms, 2),
        "reference_forward_ms": round(ref_ms, 1),
        "writers_over_forward": round(writers_ms / ref_ms, 4),
        "parquet_mb_per_frame": round(parquet_mb, 4),
        "mcap_mb_per_frame": round(mcap_mb, 4),
        "share_not_forward_forwards_only": share_not_forward("forwards"),
        "share_not_forward_sync": share_not_forward("sync"),
        "share_not_forward_background": share_not_forward("background"),
        "forward_slowdown_sync": forward_slowdown("sync"),
        "forward_slowdown_background": forward_slowdown("background"),
    }
    print(json.dumps(result, indent=2))
    print(
        f"\nwriters {writers_ms:.1f} ms/frame (encode floor {result['encode_floor_ms']:.1f} ms) vs "
        f"forward {ref_ms:.0f} ms: {100 * writers_ms / ref_ms:.1f} % of one ENet forward; "
        f"wall not forward: {100 * result['share_not_forward_sync']:.1f} % synchronous, "
        f"{100 * result['share_not_forward_background']:.1f} % on the writer thread (budget 15 %); "
        f"forward slowed x{result['forward_slowdown_background']} by the writer thread"
    )


if __name__ == "__main__":
    main()
