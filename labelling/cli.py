"""``roadconf export labels JOB_DIR --out DIR``: parses, calls ``labelling.export.export_labels``, and
says what it wrote. A job that cannot be exported is one sentence and exit 3."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from common.command import EXIT_CANNOT_RUN, EXIT_INTERRUPTED, CommandParser, CommandStyle, roadconf_style
from labelling.errors import LabellingError
from labelling.export import ExportConfig, export_labels
from labelling.label_files import FORMATS
from labelling.label_studio import DEFAULT_URL_PREFIX
from labelling.selection import CHOICES, parse_selection

STYLE = roadconf_style("export")


def _count(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a positive number of frames, got {text!r}")
    return int(text)


def _threshold(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a threshold in (0, 1], got {text!r}")
    return value


def build_parser(prog: str = STYLE.prog) -> CommandParser:
    parser = CommandParser(
        prog=prog,
        description="Export what a job found for a person to correct in a labelling tool.",
        epilog=f"examples:\n  {prog} labels out/drive --out labels/ --select disagreement --count 50",
    )
    sub = parser.add_subparsers(dest="what", required=True)
    labels = sub.add_parser(
        "labels",
        help="the frames worth labelling, their images and pre-labels for CVAT (COCO) or Label Studio",
        description="The frames of a finished job (or fleet) worth a person's time, their images (as "
        "recorded), manifest.json naming each one's frame, and pre-labels to correct: the road where the "
        "fused map is at least --threshold, and the job's lane polygons. Read the corrected labels back "
        "with roadconf eval road, compare --labels or train fusion, --format coco or labelstudio.",
        epilog=f"examples:\n  {prog} labels out/drive --out labels/ --select disagreement --count 50\n"
        f"  {prog} labels out/fleet --out ls/ --select worst --count 100 --format labelstudio\n"
        f"  {prog} labels out/drive --out every/ --select every:30 --count 1000",
    )
    labels.add_argument("job_dir", type=Path, metavar="JOB_DIR", help="a finished job's (or fleet's) folder")
    labels.add_argument("--out", type=Path, required=True, metavar="DIR", help="a new folder for the export")
    labels.add_argument(
        "--select",
        type=parse_selection,
        default=parse_selection("disagreement"),
        metavar="|".join(CHOICES),
        help="disagreement: the algorithms agree least first; worst: failed frames, then over the lane "
        "limit, then disagreement; every:N every N-th frame (default: disagreement)",
    )
    labels.add_argument(
        "--count", type=_count, default=50, metavar="K", help="at most K frames (default: 50)"
    )
    labels.add_argument(
        "--format",
        choices=FORMATS,
        default=FORMATS[0],
        help="coco (CVAT, datumaro) or labelstudio (default: coco)",
    )
    labels.add_argument(
        "--threshold",
        type=_threshold,
        default=0.5,
        metavar="T",
        help="the road pre-label is C ≥ T (default: 0.5)",
    )
    labels.add_argument(
        "--url-prefix",
        default=DEFAULT_URL_PREFIX,
        metavar="URL",
        help=f"labelstudio: each task's image URL is URL + its name (default: {DEFAULT_URL_PREFIX}, Label "
        "Studio's local files with the export's folder as their root)",
    )
    labels.add_argument(
        "--previews",
        action="store_true",
        help="also write each frame with its pre-labels drawn, in previews/",
    )
    labels.add_argument("--quiet", action="store_true", help="say only what was written")
    return parser


def main(argv: Sequence[str] | None = None, style: CommandStyle = STYLE) -> int:
    """``roadconf export labels ...``; returns the exit status."""
    args = build_parser(style.prog).parse_args(argv)
    config = ExportConfig(
        args.job_dir,
        args.out,
        args.select,
        args.count,
        args.format,
        args.threshold,
        args.url_prefix,
        args.previews,
    )
    say = (lambda _text: None) if args.quiet else print
    try:
        result = export_labels(config, say)
    except LabellingError as exc:
        style.fail(exc)
        return EXIT_CANNOT_RUN
    except KeyboardInterrupt:
        print(f"{style.prog}: interrupted; the export is incomplete", file=sys.stderr)
        return EXIT_INTERRUPTED
    for warning in result.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    for missing in result.not_exported:
        print(
            f"not exported: {missing['drive']} {missing['topic']} frame {missing['frame_index']}: "
            f"{missing['why']}"
        )
    print(
        f"exported {len(result.images)} frames of {result.frames_seen} to {args.out}: "
        + ", ".join(p.name for p in result.files)
        + f", {len(result.images)} images in images/"
    )
    return 0
