#!/usr/bin/env python3
"""Process recorded drives into road confidence maps: ``python run_batch.py INPUT... --out DIR``.

Only parses arguments and calls ``job.run_job`` (or ``job.rerun_fusion`` for ``--rerun-fusion``); see
README.md for the outputs and their schema.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

# Nothing of the project is imported before ``main`` has installed the signal handlers (``job.stop``):
# a Ctrl-C or SIGTERM during those imports must end as any other interruption does.
PROG = "run_batch.py"


def __getattr__(name: str) -> Any:
    """The exit statuses (``EXIT_*``), which ``ingest.command`` declares for every command."""
    if name.startswith("EXIT_"):
        from ingest import command

        return getattr(command, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

DESCRIPTION = """\
Run ENet (Cityscapes road class) and LaneNet (TuSimple lane lines) on every camera frame of a recorded
drive, fuse them into a per-pixel road confidence map, and write DIR/frames.parquet (one row per image
message), DIR/annotated.mcap (for Foxglove), DIR/run.json and DIR/report.html."""

EPILOG = """\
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

exit status: 0 every frame was processed or recorded with its error; 1 every frame failed;
2 bad arguments; 3 the job could not run (the message says why); 4 the job stopped part way (a full
disk, an input gone): what is done is kept, rerun with --resume; 5 (--fleet) some drives failed,
the others completed (drives.parquet says why); 130 interrupted (resumable too)."""


def build_parser(prog: str = PROG) -> argparse.ArgumentParser:
    from ingest.cli import add_ingest_arguments
    from ingest.command import CommandParser

    p = CommandParser(prog=prog, description=DESCRIPTION, epilog=EPILOG.format(prog=prog))
    add = p.add_argument
    add_ingest_arguments(p, paths_nargs="*")
    add("--out", required=True, type=Path, metavar="DIR",
        help="output directory; must be new or empty, unless --resume")
    add("--resume", action="store_true",
        help="continue the job in DIR after a crash, a kill or a full disk (same INPUT and settings; "
        "a new or empty DIR starts the job; a finished one is left as it is)")
    add("--drive-name", metavar="NAME", dest="drive",
        help="the drive's name in every row of frames.parquet (default: its first input's name)")
    add("--unit-frames", type=int, default=64, metavar="N",
        help="frames per unit of work, the most a crash can cost (default: 64)")
    add("--enet-weights", type=Path, metavar="PTH",
        help="ENet checkpoint: torch_semantic_segmentation's Cityscapes layout or ours (default: "
        "$ROADCONF_ENET_WEIGHTS, else the demo checkpoint trained on synthetic drives; for real drives "
        "pass the public one, e.g. ../shared/models/enet_cityscapes.pth)")
    add("--lanenet-weights", type=Path, metavar="PTH",
        help="LaneNet checkpoint: LaneNet-PyTorch's layout or ours (default: $ROADCONF_LANENET_WEIGHTS, "
        "else the demo checkpoint; e.g. ../shared/models/lanenet_tusimple.pth)")
    add("--device", default="cpu", choices=["cpu", "cuda", "auto"],
        help="where the networks run (default: cpu)")
    add("--runtime", default="auto", choices=["auto", "openvino", "torch"],
        help="what runs the networks: openvino (the CPU runtime, its model built once per checkpoint "
        "and cached), torch (the reference; the CUDA runtime) or auto (default)")
    add("--precision", default="fp32", choices=["fp32", "bf16", "fp16"],
        help="fp32: exact, the stored masks are the original implementations' (default); bf16: fast, "
        "on the CPU's AMX units, masks >= 99.5 %% the same; fp16: CUDA only")
    add("--threads", type=int, metavar="N", help="CPU threads for the networks (default: every core)")
    add("--compile", action="store_true",
        help="torch.compile both networks (torch runtime): a slower start, faster frames on long drives")
    add("--batch-size", type=int, metavar="N",
        help="frames per submission to the networks (default: OpenVINO's streams on the CPU, 8 on CUDA)")
    add("--cpu-workers", type=int, metavar="N",
        help="worker processes for post-processing, fusion and encoding (default: none with the networks "
        "on the CPU, which keep every core busy; one per core but one, at most 8, with them on CUDA)")
    add("--clustering", default="fast", choices=["fast", "sklearn"],
        help="lane mean shift: our vectorised one or scikit-learn's reference (default: fast)")
    add("--algorithms", default="enet,lanenet", metavar="NAME[,NAME...]",
        help="the road algorithms taking part, in order, N their number: enet, lanenet (the paper's two, "
        "the default), classical (a classical ego-lane detector, no network) or an installed plug-in's "
        "(entry-point group roadconf.algorithms)")
    add("--fusion-rule", default="solidity",
        help="weight of a region: solidity (its solidity / N, the paper's; default), uniform (1 / N, the "
        "older method) or an installed plug-in's (entry-point group roadconf.fusion_rules)")
    add("--lane-method", default="robust", choices=["robust", "paper"],
        help="how lane lines become lanes: robust (a cluster holding two lines split, every line fitted "
        "x(y), lanes that follow both curves and never cross, the ego lane marked; default) or paper "
        "(the paper's exactly: lines by centroid, four-corner polygons)")
    add("--max-lanes", type=int, default=3, metavar="N",
        help="flag frames where LaneNet finds more lanes than the road can have (default: 3)")
    add("--rerun-fusion", type=Path, metavar="FROM_DIR",
        help="re-run post-processing and fusion from FROM_DIR's stored masks, without the networks "
        "(no INPUT; the fusion settings above apply)")
    add("--refuse", type=Path, metavar="FROM_DIR", dest="refuse_alias", help=argparse.SUPPRESS)
    add("--fleet", type=Path, metavar="DRIVES",
        help="process a fleet of drives on a Dask cluster: DRIVES is a folder of drives (each bag, ROS2 "
        "bag folder, .mcap, video or folder of split bags or images is one) or a .toml/.json manifest; "
        "each drive's outputs go to DIR/<drive>/, with DIR/drives.parquet, fleet.json and fleet.html")
    add("--workers", type=int, metavar="N",
        help="--fleet: worker processes of the local Dask cluster (default: as many as fill the cores "
        "with --threads each)")
    add("--scheduler", metavar="ADDRESS",
        help="--fleet: join this Dask cluster (tcp://HOST:8786 or a scheduler file) instead of a local one")
    add("--quiet", action="store_true", help="print nothing but errors")
    return p  # fmt: skip


def main(argv: list[str] | None = None, style: Any = None) -> int:
    """The command line; returns the exit status. SIGTERM (systemd, timeout, kill) acts as Ctrl-C from
    the first moment, and either one, whenever it comes, ends with one sentence and status 130 (the
    job's steps record where they stopped first; see ``job.stop``). ``style``: how it names itself
    (``roadconf run`` gives its own)."""
    from job import stop

    restore = stop.install()
    prog = PROG if style is None else style.prog
    try:
        from ingest.command import CommandStyle

        return _main(argv, style or CommandStyle(PROG, f"{PROG}: error: "))
    except BaseException as exc:
        if not _interrupted(exc):
            raise
        print(f"{prog}: interrupted while starting; rerun the command (with --resume if a job had "
              "begun in --out)", file=sys.stderr)  # fmt: skip
        return 128 + 2  # the shell's status of an interrupt (SIGINT): ingest.command may not be loaded yet
    finally:
        restore()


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


def _main(argv: list[str] | None, style: Any) -> int:
    from ingest.command import (
        EXIT_ALL_FAILED,
        EXIT_CANNOT_RUN,
        EXIT_INTERRUPTED,
        EXIT_OK,
        EXIT_STOPPED,
        with_flags,
    )

    parser = build_parser(style.prog)
    args = parser.parse_args(argv)
    if args.refuse_alias is not None:
        print(f"{style.prog}: warning: --refuse is deprecated and will go in the next release; use "
              "--rerun-fusion FROM_DIR", file=sys.stderr)  # fmt: skip
        args.rerun_fusion = args.rerun_fusion or args.refuse_alias
    if args.rerun_fusion is not None and args.paths:
        parser.error("--rerun-fusion reads FROM_DIR's outputs; give no INPUT with it")
    if args.fleet is not None and (args.paths or args.rerun_fusion is not None):
        parser.error("--fleet reads its drives from DRIVES; give no INPUT or --rerun-fusion with it")
    if args.fleet is None and (args.workers is not None or args.scheduler is not None):
        parser.error("--workers and --scheduler are --fleet's")
    # Imported after parsing, so that --help and usage errors are instant.
    from fusion.config import FusionConfig
    from inference.config import WEIGHTS_ENV, InferenceConfig
    from ingest.cli import config_from_args
    from ingest.config import IngestConfig
    from job import JobConfig, JobError, JobStopped, rerun_fusion, run_job
    from job.clock import process_start
    from postproc.config import PostprocConfig

    weights = {"enet_weights": args.enet_weights, "lanenet_weights": args.lanenet_weights}
    for field, variable in WEIGHTS_ENV.items():
        if weights[field] is None and os.environ.get(variable):
            weights[field] = Path(os.environ[variable])
    if args.rerun_fusion is None and args.fleet is None and not args.paths:
        from ingest.synthetic.demo import DEMO_FRAMES, demo_drive

        if not args.quiet:
            print(f"{style.prog}: no INPUT: processing the demo drive ({DEMO_FRAMES} synthetic frames, "
                  "generated once into the cache)", file=sys.stderr)  # fmt: skip
        args.paths = [str(demo_drive())]
    try:
        config = JobConfig(
            inputs=tuple(Path(p) for p in args.paths),
            out_dir=args.out,
            ingest=config_from_args(args, IngestConfig()),
            inference=InferenceConfig(
                **{k: v for k, v in weights.items() if v is not None},
                device=args.device,
                runtime=args.runtime,
                precision=args.precision,
                threads=args.threads,
                compile=args.compile,
                batch_size=args.batch_size,
                clustering=args.clustering,
            ),
            postproc=PostprocConfig(max_lanes=args.max_lanes, lane_method=args.lane_method),
            fusion=FusionConfig(rule=args.fusion_rule, algorithms=_names(args.algorithms)),
            progress="quiet" if args.quiet else "auto",
            unit_frames=args.unit_frames,
            cpu_workers=args.cpu_workers,
            drive=args.drive,
        )
    except ValueError as exc:
        parser.error(with_flags(str(exc)))
    if args.rerun_fusion is not None and args.resume:
        parser.error("--resume continues a job of the networks; --rerun-fusion jobs are rerun from scratch")
    if args.fleet is not None:
        return _fleet(args, config, style)
    try:
        if args.rerun_fusion is not None:
            result = rerun_fusion(args.rerun_fusion, config)
        else:
            result = run_job(config, resume=args.resume, started_at=process_start())
    except JobStopped as exc:
        style.fail(exc)
        return EXIT_STOPPED
    except JobError as exc:
        style.fail(exc)
        return EXIT_CANNOT_RUN
    except KeyboardInterrupt:
        if args.rerun_fusion is not None:
            print(f"{style.prog}: interrupted; the outputs are incomplete", file=sys.stderr)
        else:
            print(f"{style.prog}: interrupted; what is done is kept in {args.out}: rerun with --resume "
                  "to continue", file=sys.stderr)  # fmt: skip
        return EXIT_INTERRUPTED
    if not args.quiet:
        from job.summary import summary_lines

        print("\n".join(summary_lines(result)))
    if result.total and not result.ok:
        style.fail(f"all {result.total} frames failed; see {result.out_dir}/run.json")
        return EXIT_ALL_FAILED
    return EXIT_OK


def _names(text: str) -> tuple[str, ...]:
    """``a,b`` as ``("a", "b")``."""
    return tuple(name.strip() for name in text.split(",") if name.strip())


def _fleet(args: argparse.Namespace, job: object, style: Any) -> int:
    """``--fleet``: run it, say how each drive ended, and exit with the fleet's status."""
    from ingest.command import (
        EXIT_CANNOT_RUN,
        EXIT_INTERRUPTED,
        EXIT_OK,
        EXIT_SOME_DRIVES_FAILED,
        EXIT_STOPPED,
    )
    from job import JobError
    from job.clock import process_start
    from job.fleet import FleetConfig, run_fleet

    config = FleetConfig(drives=args.fleet, out_dir=args.out, job=job, workers=args.workers,  # type: ignore[arg-type]
                         threads_per_worker=args.threads, scheduler=args.scheduler)  # fmt: skip
    try:
        result = run_fleet(config, resume=args.resume, started_at=process_start())
    except JobError as exc:
        style.fail(exc)
        return EXIT_CANNOT_RUN
    except KeyboardInterrupt:
        print(f"{style.prog}: interrupted; what is done is kept in {args.out}: rerun with --resume to "
              "continue", file=sys.stderr)  # fmt: skip
        return EXIT_INTERRUPTED
    frames = sum(r["frames_total"] or 0 for r in result.rows)
    if not args.quiet:
        cluster = result.cluster
        complete = len(result.rows) - len(result.failed)
        where = f"{cluster['workers']} worker(s) x {cluster['threads_per_worker']} thread(s)"
        print(f"{complete} of {len(result.rows)} drives complete, {frames} frames in {result.wall_s:.1f} s "
              f"on {where} -> {result.out_dir}")  # fmt: skip
    for row in result.failed:
        style.fail(f"drive {row['drive']} {row['outcome']}: {row['error']}")
    if result.stopped:  # resumable: what a single job's stop says
        return EXIT_STOPPED
    return EXIT_SOME_DRIVES_FAILED if result.failed else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
