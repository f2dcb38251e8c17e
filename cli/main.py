"""``roadconf``: the project's one command-line tool, with subcommands as ``ros2 bag`` and ``mcap`` have.

``run`` and ``rerun`` are the job's own (``job.run_command``; ``run_batch.py`` is ``run`` under its old
name); the others are the stages' entry points (``python -m ingest`` …) given the ``roadconf`` style:
the same error prefix (``roadconf SUBCOMMAND: error:``) and the same exit statuses (``common.command``),
whatever the subcommand.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

from common.command import EXIT_STATUSES, EXIT_USAGE, CommandStyle, guarded, roadconf_style

Main = Callable[[Sequence[str], CommandStyle], int]


def _run(argv: Sequence[str], style: CommandStyle) -> int:
    from job.run_command import run_main

    return run_main(argv, style)


def _rerun(argv: Sequence[str], style: CommandStyle) -> int:
    from job.run_command import rerun_main

    return rerun_main(argv, style)


def _info(argv: Sequence[str], style: CommandStyle) -> int:
    from ingest.cli import main

    return main(argv, style)


def _eval(argv: Sequence[str], style: CommandStyle) -> int:
    from evaluation.cli import main

    return main(argv, style)


def _compare(argv: Sequence[str], style: CommandStyle) -> int:
    from comparison.cli import main

    return main(argv, style)


def _export(argv: Sequence[str], style: CommandStyle) -> int:
    from labelling.cli import main

    return main(argv, style)


def _train(argv: Sequence[str], style: CommandStyle) -> int:
    from training.cli import main

    return main(argv, style)


def _synth(argv: Sequence[str], style: CommandStyle) -> int:
    from synthetic.cli import main

    return main(argv, style)


def _checkpoint(argv: Sequence[str], style: CommandStyle) -> int:
    from inference.cli import main

    return main(argv, style)


#: Subcommand: (what it does, its entry point).
SUBCOMMANDS: dict[str, tuple[str, Main]] = {
    "run": ("process drives (or a --fleet of them) into confidence maps, Parquet, MCAP and a report", _run),
    "rerun": ("FROM_DIR --out DIR: re-run lanes and fusion from a finished job's stored masks", _rerun),
    "info": ("what a drive holds: duration, topics, counts, frequencies, image sizes", _info),
    "eval": (
        "score a job's road maps against labels (road), or benchmark a network: TuSimple, CULane, Cityscapes",
        _eval,
    ),
    "compare": ("RUN_A RUN_B --out DIR: what changed between two runs of a drive (or two fleets)", _compare),
    "export": (
        "labels JOB_DIR --out DIR: the frames worth labelling, with pre-labels for CVAT or Label Studio",
        _export,
    ),
    "train": ("train ENet or LaneNet, or remake the demo checkpoints", _train),
    "synth": ("write a synthetic drive with exact truth as a ROS1 bag", _synth),
    "checkpoint": ("inspect, convert or export (ONNX) a checkpoint", _checkpoint),
}

USAGE = """usage: roadconf SUBCOMMAND [ARGS...]   (roadconf SUBCOMMAND --help for its own)

Road confidence from recorded drives: ENet (road) + LaneNet (lanes), fused per pixel.

subcommands:
{table}

examples:
  roadconf info drive.bag
  roadconf run drive.bag --out out/drive --enet-weights enet.pth --lanenet-weights lanenet.pth
  roadconf rerun out/drive --lane-method paper --out out/paper
  roadconf compare out/drive out/drive_classical --out out/compare
  roadconf eval road out/drive --labels gt_image_2/ --format kitti --json road.json
  roadconf export labels out/drive --out labels/ --select disagreement --count 50
  roadconf eval tusimple --labels test_label.json --root tusimple/ --weights lanenet.pth

{statuses}
"""


def usage() -> str:
    table = "\n".join(f"  {name:11s} {what}" for name, (what, _) in SUBCOMMANDS.items())
    return USAGE.format(table=table, statuses=EXIT_STATUSES)


def main(argv: Sequence[str] | None = None) -> int:
    """``roadconf SUBCOMMAND ...``; returns the exit status."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(usage())
        return 0 if args else EXIT_USAGE
    name, rest = args[0], args[1:]
    if name not in SUBCOMMANDS:
        import difflib

        close = difflib.get_close_matches(name, SUBCOMMANDS, n=1)
        hint = f"; did you mean {close[0]}?" if close else ""
        print(
            f"roadconf: error: unknown subcommand {name!r}{hint} (one of {', '.join(SUBCOMMANDS)})",
            file=sys.stderr,
        )
        return EXIT_USAGE
    _, entry = SUBCOMMANDS[name]
    style = roadconf_style(name)
    return guarded(lambda: entry(rest, style), style.prog)  # the parsers' usage errors and --help


def console() -> None:
    """The ``roadconf`` console script (``common.command.entry_point``)."""
    from common.command import entry_point

    entry_point(main)


if __name__ == "__main__":
    console()
