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

from ingest.config import IngestConfig
from ingest.drive import open_drive
from ingest.errors import IngestError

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
        "--topics", nargs="+", metavar="TOPIC", help="image topics to read (default: every image topic)"
    )
    parser.add_argument("--start", type=float, metavar="S", help="seconds from the drive's start")
    parser.add_argument("--end", type=float, metavar="S", help="seconds from the drive's start")
    parser.add_argument("--every", type=int, default=1, metavar="N", help="keep every N-th frame of a topic")


def config_from_args(args: argparse.Namespace, base: IngestConfig | None = None) -> IngestConfig:
    """An ``IngestConfig`` from parsed flags (``--topics a,b c`` works too); raises ``IngestConfigError``."""
    topics = None
    if args.topics:
        topics = tuple(t for item in args.topics for t in item.split(",") if t)
    config = base or IngestConfig()
    return replace(config, topics=topics, start_s=args.start, end_s=args.end, every=args.every)


def _summary(paths: Sequence[str], config: IngestConfig, decode: bool) -> int:
    with open_drive(paths, config) as drive:
        for source in drive.sources:
            print(f"{source} [{drive.source_kind(source)}]")
            types = drive.message_types(source)
            for topic, (lo, hi) in drive.ranges(source).items():
                print(f"  {topic} ({types[topic]}): indices {lo}..{hi}")
        print(f"{drive.count()} frames selected")
        if decode:
            tally: Counter[str] = Counter()
            for batch in drive.batches():
                tally.update(frame.status for frame in batch)
            print("decoded: " + ", ".join(f"{n} {kind}" for kind, n in sorted(tally.items())))
        for warning in drive.warnings:
            print(f"warning: {warning}", file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m ingest``; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m ingest", description=__doc__.splitlines()[0])
    add_ingest_arguments(parser)
    parser.add_argument("--decode", action="store_true", help="decode every selected frame")
    args = parser.parse_args(argv)
    try:
        return _summary(args.paths, config_from_args(args), args.decode)
    except IngestError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INPUT_ERROR
