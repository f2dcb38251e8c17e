"""``python -m training``: train ENet or LaneNet on a dataset folder, or make the demo checkpoints.

- ``enet --data CITYSCAPES_ROOT --out DIR``: ENet on a Cityscapes-layout folder.
- ``lanenet --data TUSIMPLE_ROOT --out DIR``: LaneNet on a TuSimple-layout folder (or one label file).
- ``demo [--out inference/demo_weights]``: both networks on generated scenes (``training.demo``).
- ``fusion JOB_DIR... --format F --out RULE.json``: the learned fusion rule, fitted to road labels
  (``training.fusion_fit``).

``--resume`` continues the run in ``--out`` exactly where its last state was saved. A bad folder,
setting or state prints one sentence and exits 2; Ctrl-C exits 130 saying how to resume.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

from common.command import EXIT_CANNOT_RUN, EXIT_INTERRUPTED, CommandParser, CommandStyle, size_argument
from inference.errors import InferenceError
from inference.meta import ENET, LANENET
from training.config import TrainConfig

PROG = "python -m training"
DEFAULTS = {f.name: f.default for f in fields(TrainConfig)}


def _common(parser: argparse.ArgumentParser) -> None:
    d = DEFAULTS
    parser.add_argument("--data", type=Path, required=True, help="the dataset folder")
    parser.add_argument("--out", type=Path, required=True, help="folder for the state, checkpoint and report")
    parser.add_argument("--steps", type=int, default=d["steps"], help="optimiser steps (default %(default)s)")
    parser.add_argument("--batch-size", type=int, default=d["batch_size"], help="default %(default)s")
    parser.add_argument("--lr", type=float, default=d["lr"], help="Adam learning rate (default %(default)s)")
    parser.add_argument("--weight-decay", type=float, default=d["weight_decay"], help="default %(default)s")
    parser.add_argument("--seed", type=int, default=d["seed"], help="default %(default)s")
    parser.add_argument("--device", choices=("cpu", "cuda", "auto"), default=d["device"])
    parser.add_argument("--threads", type=int, help="torch CPU threads (default: all cores)")
    parser.add_argument("--workers", type=int, default=d["workers"], help="DataLoader workers (default 0)")
    parser.add_argument(
        "--checkpoint-every", type=int, default=d["checkpoint_every"], help="default %(default)s"
    )
    parser.add_argument("--resume", action="store_true", help="continue the run whose state is in --out")
    parser.add_argument("--input-size", type=size_argument, help="WIDTHxHEIGHT the checkpoint runs at")
    parser.add_argument("--init", type=Path, help="start from this checkpoint (e.g. the public one)")
    parser.add_argument("--half-weights", action="store_true", help="store the final weights as float16")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


LEGACY = CommandStyle(PROG)


def _fusion_parser(sub: Any, prog: str) -> None:
    from evaluation.road_labels import ROAD_FORMATS
    from training.fusion_fit import MODELS, FitConfig

    d = {f.name: f.default for f in fields(FitConfig)}
    fusion = sub.add_parser(
        "fusion",
        help="a fusion rule learned from road labels (--fusion-rule learned), cross-validated",
        epilog=f"examples:\n  {prog} fusion out/demo --format synthetic --out rule.json\n"
        f"  {prog} fusion runs/a runs/b --labels masks/ --format mask --out rule.json",
    )
    fusion.add_argument("jobs", type=Path, nargs="+", metavar="JOB_DIR", help="finished jobs (or fleets)")
    fusion.add_argument(
        "--labels",
        type=Path,
        help="the road labels (as roadconf eval road); synthetic: the truth beside the drive",
    )
    fusion.add_argument(
        "--format",
        required=True,
        choices=ROAD_FORMATS,
        help="the labels' format",
    )
    fusion.add_argument(
        "--pairs", type=Path, metavar="CSV", help="a bag's frames and their labels (as eval road)"
    )
    fusion.add_argument("--out", type=Path, required=True, metavar="RULE.json", help="the rule file to write")
    fusion.add_argument("--model", choices=MODELS, default=d["model"], help="default %(default)s")
    fusion.add_argument(
        "--pixels-per-frame",
        type=int,
        default=d["pixels_per_frame"],
        help="pixels sampled a frame (default %(default)s)",
    )
    fusion.add_argument(
        "--folds", type=int, default=d["folds"], help="cross-validation folds at most (default %(default)s)"
    )
    fusion.add_argument(
        "--seed", type=int, default=d["seed"], help="the sampling's seed (default %(default)s)"
    )


def _fit_fusion(args: argparse.Namespace) -> None:
    from training.fusion_fit import FitConfig, fit_fusion

    config = FitConfig(
        jobs=tuple(args.jobs),
        format=args.format,
        out=args.out,
        labels=args.labels,
        pairs=args.pairs,
        model=args.model,
        pixels_per_frame=args.pixels_per_frame,
        folds=args.folds,
        seed=args.seed,
    )
    document = fit_fusion(config, print)
    every = document["cross_validation"]["all_folds"]
    print(
        f"wrote {args.out}: held out, MaxF {every['learned']['max_f']:.4f} against solidity's "
        f"{every['solidity']['max_f']:.4f} (use: --fusion-rule learned --fusion-model {args.out})"
    )


def build_parser(prog: str = PROG) -> argparse.ArgumentParser:
    parser = CommandParser(
        prog=prog,
        description="Train ENet or LaneNet on a dataset folder, fit the learned fusion rule, or make the "
        "demo checkpoints.",
        epilog=f"examples:\n  {prog} lanenet --data tusimple/ --out runs/lanenet\n"
        f"  {prog} enet --data cityscapes/ --out runs/enet --resume",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    d = DEFAULTS
    enet = sub.add_parser(
        "enet",
        help="ENet on a Cityscapes-layout folder",
        epilog=f"examples:\n  {prog} enet --data cityscapes/ --out runs/enet\n"
        f"  {prog} enet --data cityscapes/ --out runs/enet --resume",
    )
    _common(enet)
    enet.add_argument(
        "--split", default=d["split"], help="split of leftImg8bit/ and gtFine/ (default %(default)s)"
    )
    enet.add_argument(
        "--crop",
        type=int,
        nargs=2,
        metavar=("MIN", "MAX"),
        default=(d["crop_min"], d["crop_max"]),
        help="square crops grow from MIN to MAX (default %(default)s)",
    )
    enet.add_argument("--crop-stages", type=int, default=d["crop_stages"], help="default %(default)s")
    enet.add_argument("--scale", type=float, nargs=2, metavar=("MIN", "MAX"), default=d["scale_range"])
    enet.add_argument(
        "--rotation", type=float, default=d["rotation_deg"], help="+- degrees (default %(default)s)"
    )
    enet.add_argument("--no-class-weights", action="store_true", help="plain cross-entropy, no 1/ln(c + p)")
    lane = sub.add_parser(
        LANENET,
        help="LaneNet on a TuSimple-layout folder",
        epilog=f"examples:\n  {prog} lanenet --data tusimple/ --out runs/lanenet",
    )
    _common(lane)
    lane.add_argument(
        "--thickness-720",
        type=float,
        default=d["lane_thickness_720"],
        help="lane-line thickness at 720 rows (default %(default)s)",
    )
    lane.add_argument("--scale", type=float, nargs=2, metavar=("MIN", "MAX"), default=d["lane_scale_range"])
    lane.add_argument(
        "--rotation", type=float, default=d["lane_rotation_deg"], help="+- degrees (default %(default)s)"
    )
    lane.add_argument("--dim", type=float, nargs=2, metavar=("MIN", "MAX"), default=d["dim_range"])
    lane.add_argument("--delta-v", type=float, default=d["delta_v"], help="default %(default)s")
    lane.add_argument("--delta-d", type=float, default=d["delta_d"], help="default %(default)s")
    _fusion_parser(sub, prog)
    demo = sub.add_parser(
        "demo",
        help="the demo checkpoints, trained on generated scenes",
        epilog=f"examples:\n  {prog} demo\n  {prog} demo --out /tmp/demo_weights",
    )
    demo.add_argument("--out", type=Path, default=Path("inference/demo_weights"), help="default %(default)s")
    demo.add_argument(
        "--frames", type=int, default=360, help="scenes in the training pool (default %(default)s)"
    )
    demo.add_argument("--enet-steps", type=int, default=600, help="default %(default)s")
    demo.add_argument("--lanenet-steps", type=int, default=500, help="default %(default)s")
    demo.add_argument("--heldout", type=int, default=24, help="held-out scenes scored (default %(default)s)")
    demo.add_argument("--threads", type=int, default=1, help="torch CPU threads (default %(default)s)")
    demo.add_argument("--seed", type=int, default=0, help="default %(default)s")
    demo.add_argument(
        "--work", type=Path, help="keep the training states here (resumable); default: a temp folder"
    )
    demo.add_argument("--no-progress", action="store_true")
    return parser


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The ``TrainConfig`` an ``enet`` or ``lanenet`` command line asks for."""
    common = {
        "task": args.command,
        "data": args.data,
        "out_dir": args.out,
        "steps": args.steps,
        "batch_size": args.batch_size,
        "lr": args.lr,
        "weight_decay": args.weight_decay,
        "seed": args.seed,
        "device": args.device,
        "threads": args.threads,
        "workers": args.workers,
        "checkpoint_every": args.checkpoint_every,
        "resume": args.resume,
        "input_size": args.input_size,
        "init_weights": args.init,
        "weights_dtype": "float16" if args.half_weights else "float32",
        "progress": not args.no_progress,
    }
    if args.command == ENET:
        return TrainConfig(
            **common,
            split=args.split,
            crop_min=args.crop[0],
            crop_max=args.crop[1],
            crop_stages=args.crop_stages,
            scale_range=tuple(args.scale),
            rotation_deg=args.rotation,
            class_weighting=not args.no_class_weights,
        )
    return TrainConfig(
        **common,
        lane_thickness_720=args.thickness_720,
        lane_scale_range=tuple(args.scale),
        lane_rotation_deg=args.rotation,
        dim_range=tuple(args.dim),
        delta_v=args.delta_v,
        delta_d=args.delta_d,
    )


def _run(args: argparse.Namespace) -> None:
    if args.command == "fusion":
        _fit_fusion(args)
        return
    if args.command == "demo":
        from training.demo import train_demo

        result = train_demo(
            args.out,
            frames=args.frames,
            enet_steps=args.enet_steps,
            lanenet_steps=args.lanenet_steps,
            heldout_frames=args.heldout,
            threads=args.threads,
            seed=args.seed,
            work_dir=args.work,
            progress=not args.no_progress,
        )
        print(f"wrote {result.enet} and {result.lanenet}")
        return
    from training.loop import train

    config = config_from_args(args)
    result = train(config)
    last = result.history[-1] if result.history else {}
    losses = " ".join(f"{k}={v:.4g}" for k, v in last.items() if k not in ("step", "lr"))
    print(f"wrote {result.checkpoint} after {result.step} of {config.steps} steps ({losses})")


def main(argv: Sequence[str] | None = None, style: CommandStyle = LEGACY) -> int:
    args = build_parser(style.prog).parse_args(argv)
    try:
        _run(args)
    except InferenceError as exc:
        style.fail(exc)
        return EXIT_CANNOT_RUN
    except KeyboardInterrupt:
        if args.command == "fusion":
            hint = "nothing was written"
        elif args.command != "demo":
            hint = f"the last saved state is in {args.out}; run the same command with --resume to continue"
        elif args.work is not None:
            hint = f"the last saved states are in {args.work}; run the same command to continue"
        else:
            hint = "nothing was kept (give --work to make the demo resumable)"
        print(f"{style.prog}: interrupted; {hint}.", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0
