"""``roadconf compare RUN_A RUN_B --out DIR``: parses, calls ``comparison.run.compare_runs``, and says
what changed. Runs that cannot be compared are one sentence and exit 3."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from common.command import (
    EXIT_CANNOT_RUN,
    EXIT_INTERRUPTED,
    CommandParser,
    CommandStyle,
    roadconf_style,
)
from common.settings import add_settings, given
from comparison.errors import CompareError
from evaluation.errors import EvaluationError
from evaluation.road_labels import ROAD_FORMATS
from job.fleet_config import FleetConfig

STYLE = roadconf_style("compare")
#: The cluster's settings (``--workers``, ``--scheduler``), declared once with the fleet's.
_CLUSTER = {"fleet": FleetConfig}


def build_parser(prog: str = STYLE.prog) -> CommandParser:
    parser = CommandParser(
        prog=prog,
        description="What changed between two runs of the same drive (or two fleets of the same drives): "
        "what differs in their settings, algorithms and checkpoints, and each frame's change of the road "
        "confidence, written as compare.parquet, compare.mcap (for Foxglove) and compare.html.",
        epilog=f"examples:\n  {prog} out/drive out/drive_classical --out out/compare\n"
        f"  {prog} out/demo out/demo_uniform --out out/cmp --format synthetic   (the demo's own truth)\n"
        f"  {prog} fleet_a/ fleet_b/ --out out/fleets --labels masks/ --format mask",
    )
    parser.add_argument("run_a", type=Path, metavar="RUN_A", help="a finished job's (or fleet's) folder")
    parser.add_argument("run_b", type=Path, metavar="RUN_B", help="the run to compare with it")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="where the comparison goes")
    parser.add_argument(
        "--labels",
        type=Path,
        metavar="PATH",
        help="road labels to score both runs by, as roadconf eval road reads them (a synthetic drive's "
        "truth beside it is found without)",
    )
    parser.add_argument("--format", choices=ROAD_FORMATS, help="the labels' format")
    parser.add_argument("--pairs", type=Path, metavar="CSV", help="a bag's frames paired with their labels")
    add_settings(parser, _CLUSTER, "compare")
    parser.add_argument("--quiet", action="store_true", help="say only the summary")
    return parser


def main(argv: Sequence[str] | None = None, style: CommandStyle = STYLE) -> int:
    """``roadconf compare ...``; returns the exit status."""
    args = build_parser(style.prog).parse_args(argv)
    from comparison.run import CompareConfig, compare_runs, summary_lines

    labels = args.labels
    if labels is None and args.format == "synthetic":
        from evaluation.road_labels import default_labels
        from evaluation.road_run import job_folders, job_inputs

        try:
            labels = default_labels(args.format, job_inputs(job_folders(args.run_a)))
        except EvaluationError:
            labels = None
    if args.format is not None and labels is None and args.pairs is None:
        build_parser(style.prog).error(f"--format {args.format} needs --labels (the labels' folder or file)")
    if args.format is None and (args.labels is not None or args.pairs is not None):
        build_parser(style.prog).error(f"--labels needs --format (one of {', '.join(ROAD_FORMATS)})")
    cluster = given(args, _CLUSTER)["fleet"]
    config = CompareConfig(
        args.run_a,
        args.run_b,
        args.out,
        labels=labels,
        format=args.format,
        pairs=args.pairs,
        scheduler=cluster.get("scheduler"),
        workers=cluster.get("workers"),
    )
    say = (lambda _text: None) if args.quiet else (lambda text: print(text))
    try:
        result = compare_runs(config, say)
    except (CompareError, EvaluationError) as exc:
        style.fail(exc)
        return EXIT_CANNOT_RUN
    except KeyboardInterrupt:
        print(f"{style.prog}: interrupted; the comparison is incomplete", file=sys.stderr)
        return EXIT_INTERRUPTED
    for line in summary_lines(result):
        print(line)
    if result["kind"] == "fleet":
        print(
            f"written: {args.out}/compare.parquet, compare.json, compare.html; each drive's in "
            f"{args.out}/DRIVE/"
        )
    else:
        print(
            f"written: {args.out}/compare.parquet, compare.mcap, compare_layout.json, compare.html, "
            "compare.json"
        )
    return 0
