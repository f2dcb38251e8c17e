"""``roadconf run`` and ``roadconf rerun``: the batch job's command lines, which only parse and call.

``roadconf run INPUT... --out DIR`` runs ``job.run_job`` (``--fleet DRIVES``: ``job.fleet.run_fleet``;
``--rerun-fusion FROM_DIR``: ``job.rerun_fusion``); ``roadconf rerun FROM_DIR --out DIR`` is the last
one alone. ``run_batch.py``, the design card's entry point, is ``roadconf run`` under its own name.
Each command offers the settings that act in it, generated from their declarations (``job.options``):
``rerun`` has no network's or drive's settings, and ``run`` refuses them with ``--rerun-fusion``.

Nothing heavy is imported before the signal handlers are in place (``job.stop``): a Ctrl-C or SIGTERM
while the program starts ends as any other interruption does, one sentence and status 130.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from common.command import (
    EXIT_ALL_FAILED,
    EXIT_CANNOT_RUN,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_SOME_DRIVES_FAILED,
    EXIT_STATUSES,
    EXIT_STOPPED,
    CommandParser,
    CommandStyle,
)

RUN_DESCRIPTION = """\
Run ENet (Cityscapes road class) and LaneNet (TuSimple lane lines) on every camera frame of a recorded
drive, fuse them into a per-pixel road confidence map, and write DIR/frames.parquet (one row per image
message), DIR/annotated.mcap (for Foxglove), DIR/run.json and DIR/report.html."""

RUN_EPILOG = """\
A job killed at any moment (kill -9, a power cut, a full disk) is continued by running the same
command again with --resume: the work already saved in DIR is kept, and the outputs come out the same
as an uninterrupted run's.

checkpoints: without --enet-weights / --lanenet-weights, $ROADCONF_ENET_WEIGHTS and
$ROADCONF_LANENET_WEIGHTS name them (set them once, e.g. in ~/.profile); without those either, the
demo checkpoints trained on synthetic roads are used, which mean nothing on a real drive: the job
says so loudly.

examples:
  {prog} --out out/demo                                      the synthetic demo drive
  {prog} drive.bag --out out/drive --enet-weights enet.pth --lanenet-weights lanenet.pth
  {prog} drive.bag --topic /cam/image_raw --start 60 --end 120 --out out/minute
  {prog} drive.bag --out out/drive --resume                  continue after a kill
  {prog} --rerun-fusion out/drive --lane-method paper --out out/paper
  {prog} --fleet drives/ --out out/fleet --workers 2

{statuses}"""

RERUN_DESCRIPTION = """\
Re-run post-processing and fusion from a finished job's stored masks (FROM_DIR/frames.parquet, the
frames in FROM_DIR/annotated.mcap), without the networks, under other post-processing and fusion
settings: lanes, tracks, the temporal map and everything that depends on the algorithms' number N are
computed again."""

RERUN_EPILOG = """\
examples:
  {prog} out/drive --out out/paper --lane-method paper
  {prog} out/drive --out out/three --algorithms enet,lanenet,classical
  {prog} out/drive --out out/uniform --fusion-rule uniform

{statuses}"""

#: The command a ``--fleet`` run's own settings act in.
FLEET = "fleet"


def _sections(with_fleet: bool) -> dict[str, type]:
    from job.fleet_config import FleetConfig
    from job.options import SECTIONS

    return {**SECTIONS, FLEET: FleetConfig} if with_fleet else dict(SECTIONS)


def build_run_parser(prog: str) -> CommandParser:
    """``roadconf run``'s (and ``run_batch.py``'s) parser: the job's settings, the fleet's, the modes."""
    from ingest.cli import add_inputs
    from job.options import add_job_settings

    p = CommandParser(
        prog=prog, description=RUN_DESCRIPTION, epilog=RUN_EPILOG.format(prog=prog, statuses=EXIT_STATUSES)
    )
    add_inputs(p, optional=True)
    p.add_argument(
        "--out",
        required=True,
        type=Path,
        metavar="DIR",
        help="output directory; must be new or empty, unless --resume",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the job in DIR after a crash, a kill or a full disk (same INPUT and "
        "settings; a new or empty DIR starts the job; a finished one is left as it is)",
    )
    add_job_settings(p, ("run", FLEET), _sections(with_fleet=True))
    p.add_argument(
        "--rerun-fusion",
        type=Path,
        metavar="FROM_DIR",
        help="re-run post-processing and fusion from FROM_DIR's stored masks, without the "
        "networks (no INPUT; the post-processing and fusion settings apply; as roadconf "
        "rerun)",
    )
    p.add_argument("--refuse", type=Path, metavar="FROM_DIR", dest="refuse_alias", help=argparse.SUPPRESS)
    p.add_argument(
        "--fleet",
        type=Path,
        metavar="DRIVES",
        help="process a fleet of drives on a Dask cluster: DRIVES is a folder of drives (each "
        "bag, ROS2 bag folder, .mcap, video or folder of split bags or images is one) or a "
        ".toml/.json manifest; each drive's outputs go to DIR/<drive>/, with DIR/drives.parquet, "
        "fleet.json and fleet.html",
    )
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    return p


def build_rerun_parser(prog: str) -> CommandParser:
    """``roadconf rerun``'s parser: the settings that act in a fusion re-run, and nothing else."""
    from job.options import add_job_settings

    p = CommandParser(
        prog=prog,
        description=RERUN_DESCRIPTION,
        epilog=RERUN_EPILOG.format(prog=prog, statuses=EXIT_STATUSES),
    )
    p.add_argument("rerun_fusion", type=Path, metavar="FROM_DIR", help="a finished job's output directory")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="a new output directory")
    # the job's other flags too, hidden: a re-run says they do not act in it, not that they are unknown
    add_job_settings(p, "rerun", _sections(with_fleet=True), hidden_from=("run", FLEET))
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    return p


def _interrupted(exc: BaseException | None) -> bool:
    """Whether ``exc`` is, or was raised from, Ctrl-C or SIGTERM (an extension module being imported
    when the signal came fails with an ``ImportError`` raised from it)."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _guarded(argv: Sequence[str], style: CommandStyle, rerun: bool) -> int:
    """Run a command with the signal handlers installed first (see the module docstring)."""
    from job import stop

    restore = stop.install()
    try:
        return _rerun_main(list(argv), style) if rerun else _run_main(list(argv), style)
    except BaseException as exc:
        if not _interrupted(exc):
            raise
        print(
            f"{style.prog}: interrupted while starting; rerun the command (with --resume if a job had "
            "begun in --out)",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    finally:
        restore()


def run_main(argv: Sequence[str], style: CommandStyle) -> int:
    """``roadconf run ARGS`` (and ``run_batch.py ARGS``); returns the exit status."""
    return _guarded(argv, style, rerun=False)


def rerun_main(argv: Sequence[str], style: CommandStyle) -> int:
    """``roadconf rerun FROM_DIR --out DIR ARGS``; returns the exit status."""
    return _guarded(argv, style, rerun=True)


#: Why a network's or a drive's setting does not act in a re-run.
_NOT_IN_A_RERUN = (
    "in a fusion re-run (it runs no network and reads no drive: it fuses the source's stored masks)"
)


def _refuse_out_of_scope(parser: CommandParser, args: argparse.Namespace, command: str, why: str) -> None:
    """A usage error for a setting given that does not act in ``command``."""
    from job.options import flag_of, given_settings, settings_acting_in

    where = _sections(with_fleet=True)
    stray = [p for p in given_settings(args, where) if p not in settings_acting_in(command, where)]
    if stray:
        flags = ", ".join(dict.fromkeys(flag_of(p, where) for p in stray))
        verb, them = ("does", "it") if len(stray) == 1 else ("do", "them")
        parser.error(f"{flags} {verb} not act {why}; leave {them} out")


def _run_main(argv: list[str], style: CommandStyle) -> int:
    parser = build_run_parser(style.prog)
    args = parser.parse_args(argv)
    if args.refuse_alias is not None:
        print(
            f"{style.prog}: warning: --refuse is deprecated and will go in the next release; use "
            "--rerun-fusion FROM_DIR",
            file=sys.stderr,
        )
        args.rerun_fusion = args.rerun_fusion or args.refuse_alias
    if args.rerun_fusion is not None:
        if args.paths:
            parser.error("--rerun-fusion reads FROM_DIR's outputs; give no INPUT with it")
        if args.resume:
            parser.error(
                "--resume continues a job of the networks; --rerun-fusion jobs are rerun from scratch"
            )
        _refuse_out_of_scope(parser, args, "rerun", _NOT_IN_A_RERUN)
        return _rerun(parser, args, style)
    if args.fleet is not None:
        if args.paths:
            parser.error("--fleet reads its drives from DRIVES; give no INPUT or --rerun-fusion with it")
        return _fleet(parser, args, style)
    _refuse_out_of_scope(parser, args, "run", "without --fleet")
    if not args.paths:
        from synthetic.demo import DEMO_FRAMES, demo_drive

        busy = _busy(Path(args.out))  # said now, not after making the demo drive (~20 s the first time)
        if busy:
            style.fail(busy)
            return EXIT_CANNOT_RUN
        if not args.quiet:
            print(
                f"{style.prog}: no INPUT: processing the demo drive ({DEMO_FRAMES} synthetic frames, "
                "generated once into the cache)",
                file=sys.stderr,
            )
        args.paths = [str(demo_drive())]
        # the README's first command, run again: the demo's job in --out is continued, or found done
        args.resume = args.resume or _holds_a_job(Path(args.out))
    from job.workdir import holds_finished_job

    # the same command on a finished job finds it complete; other settings are refused, naming them
    args.resume = args.resume or holds_finished_job(Path(args.out))
    return _run(parser, args, style)


def _busy(out: Path) -> str | None:
    """Why ``out`` cannot be used now (another process holds it), or None."""
    from job import JobError
    from job.workdir import lock_out_dir, unlock_out_dir

    if not out.is_dir():
        return None
    try:
        unlock_out_dir(lock_out_dir(out))
    except JobError as exc:
        return str(exc)
    return None


def _holds_a_job(out: Path) -> bool:
    from job.manifest import PROGRESS_JSON

    return (out / PROGRESS_JSON).is_file()


def _rerun_main(argv: list[str], style: CommandStyle) -> int:
    parser = build_rerun_parser(style.prog)
    args = parser.parse_args(argv)
    _refuse_out_of_scope(parser, args, "rerun", _NOT_IN_A_RERUN)
    return _rerun(parser, args, style)


def _job_config(parser: CommandParser, args: argparse.Namespace, inputs: Sequence[str]) -> Any:
    from job.options import UsageError, job_config

    try:
        return job_config(
            args, [Path(p) for p in inputs], args.out, progress="quiet" if args.quiet else "auto"
        )
    except UsageError as exc:
        parser.error(str(exc))


def _flagged(exc: BaseException) -> str:
    """A job's refusal as the command line says it: each setting it names called by its flag."""
    from common.settings import naming
    from job.options import flag_of

    return naming(exc, flag_of)


def _run(parser: CommandParser, args: argparse.Namespace, style: CommandStyle) -> int:
    from job.clock import process_start
    from job.networks_loading import NetworksLoading

    config = _job_config(parser, args, args.paths)
    loading = NetworksLoading(config)
    loading.start_early()  # compiling overlaps the job's imports, where the model cache is warm
    try:
        from job import JobError, JobStopped, run_job
    except BaseException:
        loading.close()
        raise
    try:
        result = run_job(config, resume=args.resume, started_at=process_start(), loading=loading)
    except JobStopped as exc:
        style.fail(exc)
        return EXIT_STOPPED
    except JobError as exc:
        style.fail(_flagged(exc))
        return EXIT_CANNOT_RUN
    except KeyboardInterrupt:
        return _kept(args, style)
    return _ended(result, args, style)


def _rerun(parser: CommandParser, args: argparse.Namespace, style: CommandStyle) -> int:
    from common.settings import given
    from job import JobError, rerun_fusion
    from job.clock import process_start

    config = _job_config(parser, args, ())
    try:  # from the source job's settings, changing only those given
        settings = given(args, _sections(with_fleet=False))
        result = rerun_fusion(args.rerun_fusion, config, settings, started_at=process_start())
    except JobError as exc:
        style.fail(_flagged(exc))
        return EXIT_CANNOT_RUN
    except KeyboardInterrupt:
        print(f"{style.prog}: interrupted; the outputs are incomplete", file=sys.stderr)
        return EXIT_INTERRUPTED
    return _ended(result, args, style)


def _drive_warnings(out_dir: Path, rows: Sequence[dict[str, Any]]) -> list[tuple[str, list[str]]]:
    """Each finished drive's warnings, as its run.json has them (none: left out)."""
    from reports.errors import ReportsError
    from reports.layout import RUN_JSON
    from reports.run_json import read_run_json

    found = []
    for row in rows:
        report = row.get("report")  # the drive's folder (a drive named like the fleet's files has another)
        folder = Path(out_dir) / Path(report).parent if report else Path(out_dir) / str(row["drive"])
        try:
            warnings = read_run_json(folder / RUN_JSON).get("warnings") or []
        except (ReportsError, OSError):
            continue
        if warnings:
            found.append((str(row["drive"]), [str(w) for w in warnings]))
    return found


def _kept(args: argparse.Namespace, style: CommandStyle) -> int:
    """What a job or a fleet interrupted says: its work is kept, ``--resume`` continues it."""
    print(
        f"{style.prog}: interrupted; what is done is kept in {args.out}: rerun with --resume to continue",
        file=sys.stderr,
    )
    return EXIT_INTERRUPTED


def _ended(result: Any, args: argparse.Namespace, style: CommandStyle) -> int:
    """What a finished job prints, and its status."""
    if not args.quiet:
        from job.summary import summary_lines

        print("\n".join(summary_lines(result)))
    if result.total and not result.ok:
        style.fail(f"all {result.total} frames failed; see {result.out_dir}/run.json")
        return EXIT_ALL_FAILED
    return EXIT_OK


def _fleet(parser: CommandParser, args: argparse.Namespace, style: CommandStyle) -> int:
    """``--fleet``: run it, say how each drive ended, and exit with the fleet's status."""
    from common.settings import given
    from job import JobError, JobStopped
    from job.clock import process_start
    from job.fleet import FleetConfig, finished_fleet, run_fleet

    job = _job_config(parser, args, ())
    own = given(args, {FLEET: FleetConfig})[FLEET]
    # the same command on a finished fleet finds it complete; other settings are refused, naming them
    args.resume = args.resume or finished_fleet(Path(args.out)) is not None
    config = FleetConfig(
        drives=args.fleet, out_dir=args.out, job=job, threads_per_worker=job.inference.threads, **own
    )
    try:
        result = run_fleet(config, resume=args.resume, started_at=process_start())
    except JobStopped as exc:
        style.fail(exc)
        return EXIT_STOPPED
    except JobError as exc:
        style.fail(_flagged(exc))
        return EXIT_CANNOT_RUN
    except KeyboardInterrupt:
        return _kept(args, style)
    frames = sum(r["frames_total"] or 0 for r in result.rows)
    if not args.quiet:
        cluster = result.cluster
        complete = len(result.rows) - len(result.failed)
        where = f"{cluster['workers']} worker(s) x {cluster['threads_per_worker']} thread(s)"
        if result.already_complete:
            print(
                f"was complete already: {complete} of {len(result.rows)} drives, {frames} frames, processed "
                f"in {result.wall_s:.1f} s; nothing was done -> {result.out_dir}"
            )
        else:
            print(
                f"{complete} of {len(result.rows)} drives complete, {frames} frames in {result.wall_s:.1f} s "
                f"on {where} -> {result.out_dir}"
            )
        page = result.files.get("page")
        if page is not None:
            print(f"  report  {Path(page).resolve().as_uri()}")
        for drive, warnings in _drive_warnings(result.out_dir, result.rows):
            print(
                f"  warning: drive {drive}: {warnings[0]}"
                + (f" (and {len(warnings) - 1} more)" if len(warnings) > 1 else "")
            )
    for row in result.failed:
        style.fail(f"drive {row['drive']} {row['outcome']}: {row['error']}")
    if result.stopped:  # resumable: what a single job's stop says
        return EXIT_STOPPED
    return EXIT_SOME_DRIVES_FAILED if result.failed else EXIT_OK
