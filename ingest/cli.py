"""Command-line flags of the ingest stage, and ``python -m ingest``: what a drive holds.

``add_ingest_arguments`` / ``config_from_args`` give every command (``run_batch.py`` too) the same
``--topics``, ``--start``, ``--end``, ``--every`` flags. ``python -m ingest PATH...`` lists sources,
topics and frame counts; ``--decode`` also decodes every selected frame and tallies their status.
Problems with the inputs print one sentence and exit 2; a recovered truncated bag still exits 0.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from collections.abc import Sequence
from dataclasses import replace
from datetime import UTC, datetime

from ingest.command import EXIT_USAGE, CommandParser, CommandStyle, with_flags
from ingest.config import IngestConfig
from ingest.drive import open_drive
from ingest.errors import IngestConfigError, IngestError
from ingest.info import drive_lines

EXIT_INPUT_ERROR = 2


def add_ingest_arguments(parser: argparse.ArgumentParser, paths_nargs: str = "+") -> None:
    """Add the input and selection flags (``paths``, ``--topics``, ``--start``, ``--end``, ``--every``).

    ``paths_nargs="*"`` makes the inputs optional, for a command that has another mode without them.
    """
    parser.add_argument(
        "paths",
        nargs=paths_nargs,
        metavar="INPUT",
        help="ROS1 .bag files (split bags of one drive in any order), ROS2 bag folders, .mcap files, "
        "image folders or video files; together they are one drive"
        + (" (run_batch.py with none: the synthetic demo drive)" if paths_nargs == "*" else ""),
    )
    parser.add_argument(
        "--topic",
        "--topics",
        dest="topics",
        action="append",
        metavar="TOPIC",
        help="an image topic to read; repeat it or give a comma list (default: every image topic)",
    )
    parser.add_argument("--start", type=float, metavar="S", help="seconds from the drive's start")
    parser.add_argument("--end", type=float, metavar="S", help="seconds from the drive's start")
    parser.add_argument("--every", type=int, default=1, metavar="N", help="keep every N-th frame of a topic")
    parser.add_argument(
        "--start-time",
        type=_when,
        metavar="TIME",
        help="when the first frame of an image folder or video was taken (they carry no time): seconds "
        "since 1970 or an ISO 8601 date and time, e.g. 2026-12-17T09:30:00+00:00 (default: the "
        "modification time of its first file)",
    )


def _when(text: str) -> float:
    """``--start-time``: seconds since 1970, or an ISO 8601 date and time (UTC unless it says)."""
    try:
        return float(text)
    except ValueError:
        pass
    try:
        when = datetime.fromisoformat(text)
    except ValueError:
        message = f"{text!r} is neither seconds since 1970 nor an ISO 8601 time"
        raise argparse.ArgumentTypeError(message) from None
    return (when if when.tzinfo else when.replace(tzinfo=UTC)).timestamp()


def config_from_args(args: argparse.Namespace, base: IngestConfig | None = None) -> IngestConfig:
    """An ``IngestConfig`` from parsed flags (``--topic a,b --topic c``); raises ``IngestConfigError``."""
    topics = None
    if args.topics:
        topics = tuple(t for item in args.topics for t in item.split(",") if t)
    config = base or IngestConfig()
    start_time = getattr(args, "start_time", None)
    return replace(config, topics=topics, start_s=args.start, end_s=args.end, every=args.every,
                   start_time_s=start_time)  # fmt: skip


def _summary(paths: Sequence[str], config: IngestConfig, decode: bool) -> int:
    with open_drive(paths, config) as drive:
        print("\n".join(drive_lines(drive)))
        if decode:
            tally: Counter[str] = Counter()
            for batch in drive.batches():
                tally.update(frame.status for frame in batch)
            print("decoded: " + ", ".join(f"{n} {kind}" for kind, n in sorted(tally.items())))
        for warning in drive.warnings:
            print(f"warning: {warning}", file=sys.stderr)
    return 0


LEGACY = CommandStyle("python -m ingest", "error: ", bad_input=EXIT_INPUT_ERROR)


def main(argv: Sequence[str] | None = None, style: CommandStyle = LEGACY) -> int:
    """``python -m ingest`` (``roadconf info``); returns the exit status."""
    parser = CommandParser(
        prog=style.prog,
        description="What a drive holds, as ros2 bag info shows it: per input its size, duration, start "
        "and end, messages, and per topic its type, count, frequency and (images) encoding and size.",
        epilog=f"examples:\n  {style.prog} drive.bag\n  {style.prog} split_0.bag split_1.bag "
        f"--topic /camera/image_raw --start 10 --end 20\n  {style.prog} frames/ --decode",
    )
    add_ingest_arguments(parser)
    parser.add_argument("--decode", action="store_true", help="decode every selected frame")
    args = parser.parse_args(argv)
    try:
        config = config_from_args(args)
    except IngestConfigError as err:  # a bad flag value: the flag named as typed
        style.fail(with_flags(str(err)))
        return EXIT_USAGE
    try:
        return _summary(args.paths, config, args.decode)
    except IngestError as err:
        style.fail(err)
        return style.bad_input
