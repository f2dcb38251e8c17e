"""``python -m inference``: inspect, convert and export checkpoints.

- ``info CHECKPOINT``: its format, architecture, classes and pre-processing.
- ``convert CHECKPOINT OUT``: write it in our ``roadconf/v1`` format.
- ``export-onnx CHECKPOINT OUT.onnx [--size WxH] [--check IMAGE...]``: ONNX export, optionally
  checked with onnxruntime against PyTorch on the given images.

A bad checkpoint or image prints one sentence and exits 2.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import cv2
import numpy as np

from common.command import EXIT_CANNOT_RUN, CommandParser, CommandStyle, size_argument
from inference.checkpoints import convert_checkpoint, load_model
from inference.errors import InferenceError
from inference.onnx_export import check_onnx, export_onnx

#: This entry point's status for a bad input (``common.command``'s table).
LEGACY = CommandStyle("python -m inference")


def build_parser(prog: str = LEGACY.prog) -> argparse.ArgumentParser:
    parser = CommandParser(
        prog=prog,
        description=__doc__.splitlines()[0].replace("``python -m inference``: ", "").capitalize(),
        epilog=f"examples:\n  {prog} info lanenet.pth\n"
        f"  {prog} export-onnx enet.pth enet.onnx --size 1024x512",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    info = sub.add_parser(
        "info",
        help="what a checkpoint holds",
        epilog=f"examples:\n  {prog} info lanenet.pth\n  {prog} info enet.pth",
    )
    info.add_argument("checkpoint")
    convert = sub.add_parser(
        "convert",
        help="write a checkpoint in the roadconf/v1 format",
        epilog=f"examples:\n  {prog} convert lanenet_tusimple.pth lanenet_v1.pth",
    )
    convert.add_argument("checkpoint")
    convert.add_argument("out")
    export = sub.add_parser(
        "export-onnx",
        help="export to ONNX (and check it with onnxruntime)",
        epilog=f"examples:\n  {prog} export-onnx enet.pth enet.onnx --size 1024x512\n"
        f"  {prog} export-onnx lanenet.pth lanenet.onnx --check frame1.jpg frame2.jpg",
    )
    export.add_argument("checkpoint")
    export.add_argument("out")
    export.add_argument(
        "--size", type=size_argument, help="input WIDTHxHEIGHT, multiples of 8 (default: the checkpoint's)"
    )
    export.add_argument(
        "--check", nargs="+", metavar="IMAGE", help="compare onnxruntime with PyTorch on these"
    )
    return parser


def _info(path: str) -> None:
    loaded = load_model(path)
    meta = loaded.meta
    pre = meta.preprocessing
    classes = ", ".join(meta.class_names)
    print(f"{path}: {meta.arch_name} ({meta.source_format}), {meta.num_classes} classes: {classes}")
    if meta.embedding_dim:
        print(f"  embedding: {meta.embedding_dim} dimensions")
    print(
        f"  input: {pre.input_size[0]}x{pre.input_size[1]} {pre.color_order.upper()}, x * {pre.scale:.6g}, "
        f"mean {pre.mean}, std {pre.std}"
    )
    print(f"  layout: {meta.variant}")
    if loaded.subnormals_zeroed:
        print(f"  {loaded.subnormals_zeroed} subnormal weights set to 0 (speed on x86 CPUs)")


def _export(args: argparse.Namespace) -> None:
    loaded = load_model(args.checkpoint)
    path = export_onnx(loaded, args.out, input_size=args.size)
    print(f"wrote {path}")
    if args.check:
        images = []
        for name in args.check:
            try:  # read by Python, decoded from memory: OpenCV's own file functions crash on a path
                image = cv2.imdecode(np.fromfile(name, np.uint8), cv2.IMREAD_COLOR)  # that is not UTF-8
            except OSError:
                image = None
            if image is None:
                raise InferenceError(f"cannot read the image {name}.")
            images.append(image)
        check = check_onnx(loaded, path, images, input_size=args.size)
        verdict = "matches" if check.ok else "DOES NOT match"
        print(
            f"onnxruntime {verdict} PyTorch: argmax agreement {check.argmax_agreement:.5f}, "
            f"max |diff| {check.max_abs_diff}, 99th percentile {check.p99_abs_diff}"
        )
        if not check.ok:
            raise InferenceError("the ONNX export does not reproduce PyTorch's outputs.")


def main(argv: Sequence[str] | None = None, style: CommandStyle = LEGACY) -> int:
    args = build_parser(style.prog).parse_args(argv)
    try:
        if args.command == "info":
            _info(args.checkpoint)
        elif args.command == "convert":
            print(f"wrote {convert_checkpoint(args.checkpoint, args.out)}")
        else:
            _export(args)
    except InferenceError as exc:
        style.fail(exc)
        return EXIT_CANNOT_RUN
    return 0
