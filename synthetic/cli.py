"""``python -m synthetic OUT.bag --frames N --seed S``: write a synthetic drive as a ROS1 bag.

Bad requests print one sentence and exit 2.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

from common.command import EXIT_CANNOT_RUN, CommandParser, CommandStyle, size_argument
from synthetic.bag import write_drive
from synthetic.config import DEFAULT_CONFIG
from synthetic.errors import SyntheticError

PROG = "python -m synthetic"
LEGACY = CommandStyle(PROG)


def main(argv: Sequence[str] | None = None, style: CommandStyle = LEGACY) -> int:
    """``python -m synthetic``; returns the exit status."""
    parser = CommandParser(
        prog=style.prog,
        description="Write a synthetic drive (procedural road scenes with exact truth) as a ROS1 bag.",
        epilog=f"examples:\n  {style.prog} drive.bag --frames 150 --seed 7 --truth drive_truth/",
    )
    parser.add_argument("out", help="the .bag file to write")
    parser.add_argument("--frames", type=int, required=True, metavar="N", help="number of frames")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="which drive (default 0)")
    parser.add_argument(
        "--size", type=size_argument, default=(1280, 720), metavar="WxH", help="default 1280x720"
    )
    parser.add_argument("--fps", type=float, help=f"frame rate (default {DEFAULT_CONFIG.fps:g})")
    parser.add_argument("--topic", help=f"image topic (default {DEFAULT_CONFIG.image_topic})")
    parser.add_argument("--truth", metavar="DIR", help="also write the ground truth into DIR")
    parser.add_argument("--force", action="store_true", help="replace OUT if it exists")
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    args = parser.parse_args(argv)

    started = time.perf_counter()

    live = sys.stderr.isatty()  # a line rewritten in place on a terminal; a line a frame elsewhere (a log)

    def progress(index: int, _frame) -> None:
        if args.quiet:
            return
        if live:
            print(f"\rframe {index + 1}/{args.frames}", end="", file=sys.stderr, flush=True)
        else:
            print(f"frame {index + 1}/{args.frames}", file=sys.stderr, flush=True)

    try:
        written = write_drive(
            args.out,
            args.frames,
            args.seed,
            args.size,
            args.fps,
            args.topic,
            truth_dir=args.truth,
            overwrite=args.force,
            progress=progress,
        )
    except SyntheticError as err:
        style.fail(err)
        return EXIT_CANNOT_RUN
    finally:
        if not args.quiet and live:
            print(file=sys.stderr)
    seconds = time.perf_counter() - started
    width, height = written.size
    stamps = written.stamps_ns
    lasts = (stamps[-1] - stamps[0]) / 1e9 if len(stamps) > 1 else 0.0  # what `roadconf info` says it lasts
    print(
        f"{written.path}: {written.frames} frames {width}x{height} bayer_rggb8 on {written.image_topic} "
        f"(+ {written.info_topic}), seed {args.seed}, lasting {lasts:.3f} s; written in {seconds:.1f} s"
    )
    if written.truth_dir is not None:
        print(f"ground truth in {written.truth_dir}")
    return 0
