"""``python -m evaluation {cityscapes,tusimple,culane}``: run a network on a benchmark folder,
print the table, optionally write it as JSON. Bad input is one sentence on stderr and exit 1."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from common.command import EXIT_CANNOT_RUN, EXIT_INTERRUPTED, EXIT_USAGE, CommandParser, CommandStyle
from common.progress_line import ProgressLine
from common.settings import add_settings, comma_list, given
from evaluation.config import CulaneSettings, EvaluationConfig
from evaluation.destinations import refuse_holding, refuse_overwriting
from evaluation.errors import EvaluationError, EvaluationUsageError
from evaluation.road_labels import FORMATS
from evaluation.text_files import shown
from inference.config import InferenceConfig
from inference.errors import InferenceError
from postproc.config import PostprocConfig

if TYPE_CHECKING:
    from evaluation.predict import LaneModel

T = TypeVar("T")


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _common(parser: argparse.ArgumentParser, batch_size: int | None) -> None:
    parser.add_argument("--weights", type=Path, help="checkpoint (default: the demo one of this network)")
    parser.add_argument("--json", type=Path, help="also write the results here as JSON")
    parser.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"))
    parser.add_argument("--threads", type=_positive_int, help="torch CPU threads (default: all cores)")
    shown = "1 on the CPU, 8 on CUDA" if batch_size is None else str(batch_size)
    parser.add_argument(
        "--batch-size", type=_positive_int, default=batch_size, help=f"frames per forward pass ({shown})"
    )
    parser.add_argument("--limit", type=_positive_int, help="evaluate only the first N frames")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


LEGACY = CommandStyle("python -m evaluation")


def build_parser(prog: str = LEGACY.prog) -> argparse.ArgumentParser:
    parser = CommandParser(
        prog=prog,
        description="Benchmark the networks (Cityscapes mIoU of ENet, TuSimple or CULane lanes of LaneNet), "
        "or score a finished job's road confidence maps against road labels (road).",
        epilog=f"examples:\n  {prog} road out/drive --labels kitti/training --format kitti --json road.json\n"
        f"  {prog} tusimple --labels test_label.json --root tusimple/ --weights "
        f"lanenet.pth\n  {prog} culane --list list/test.txt --root CULane/ --weights lanenet.pth\n"
        f"  {prog} cityscapes --root cityscapes/ --weights enet.pth --json miou.json",
    )
    sub = parser.add_subparsers(dest="benchmark", required=True)
    road = sub.add_parser(
        "road",
        help="a finished job's maps (or a fleet's, drive by drive) scored against road labels, as KITTI's "
        "road benchmark scores them: MaxF, AP, IoU, ECE",
        epilog=f"examples:\n  {prog} road out/drive --labels kitti/training --format kitti --json road.json "
        f"--html road.html\n  {prog} road out/demo --format synthetic --json demo.json   (the demo's truth)\n"
        f"  {prog} road out/drive --labels masks/ --format mask --pairs pairs.csv --json road.json\n"
        f"  {prog} road out/clip --labels label.json --format tusimple --json lanes.json   (the lanes task)",
    )
    road.add_argument("job_dir", type=Path, metavar="JOB_DIR", help="a finished job's (or fleet's) folder")
    road.add_argument("--format", required=True, choices=tuple(FORMATS), help="the labels' format")
    road.add_argument(
        "--labels",
        type=Path,
        metavar="PATH",
        help="the labels: a folder (kitti, cityscapes, mask, synthetic, culane), a TuSimple label "
        "file, or a COCO file or Label Studio export beside the manifest.json of roadconf export labels "
        "(coco, labelstudio); synthetic: the truth beside the job's drive by default",
    )
    road.add_argument("--json", type=Path, required=True, metavar="OUT", help="write the scores here")
    road.add_argument(
        "--html", type=Path, metavar="OUT", help="also write a page: curves, reliability, worst frames"
    )
    road.add_argument(
        "--rules",
        type=comma_list,
        default=(),
        metavar="RULE[,RULE...]",
        help="also score the map made again under each of these fusion rules (learned:RULE.json: the "
        "learned rule of that file, from roadconf train fusion)",
    )
    road.add_argument(
        "--pairs",
        type=Path,
        metavar="CSV",
        help="a bag's frames and their labels: columns topic, frame_index (or stamp_ns), label",
    )
    road.add_argument(
        "--stored-only",
        action="store_true",
        help="score the stored maps alone (fused, temporal): no map made again from the masks",
    )
    road.add_argument("--quiet", action="store_true", help="no progress on stderr")
    city = sub.add_parser(
        "cityscapes",
        help="per-class IoU and mIoU over the 19 train ids",
        epilog=f"examples:\n  {prog} cityscapes --root cityscapes/ --weights enet.pth --json miou.json\n"
        f"  {prog} cityscapes --root cityscapes/ --weights enet.pth --limit 50 --save-predictions preds/",
    )
    city.add_argument("--root", type=Path, required=True, help="folder with leftImg8bit/ and gtFine/")
    city.add_argument("--split", default="val", help="sub-folder of leftImg8bit/ and gtFine/ (val)")
    city.add_argument(
        "--save-predictions",
        type=Path,
        metavar="DIR",
        help="write each prediction as a label-id PNG (for cityscapesscripts)",
    )
    _common(city, None)
    lanes = sub.add_parser(
        "tusimple",
        help="accuracy, FP and FN of TuSimple's lane benchmark",
        epilog=f"examples:\n  {prog} tusimple --labels test_label.json --root tusimple/ --weights "
        f"lanenet.pth\n  {prog} tusimple --labels test_label.json --predictions submission.json",
    )
    lanes.add_argument(
        "--labels", type=Path, nargs="+", required=True, help="TuSimple label JSON-lines file(s)"
    )
    lanes.add_argument("--root", type=Path, help="folder the labels' image paths start from")
    lanes.add_argument("--image-field", default="raw_file", help="label field with the image path (raw_file)")
    lanes.add_argument(
        "--predictions",
        type=Path,
        metavar="FILE",
        help="score this submission file instead of running LaneNet",
    )
    lanes.add_argument("--save-predictions", type=Path, metavar="FILE", help="write the submission file")
    defaults = EvaluationConfig()
    lanes.add_argument(
        "--pixel-thresh",
        type=float,
        default=defaults.pixel_thresh,
        help="x tolerance in px before angle scaling (20 at 1280x720)",
    )
    lanes.add_argument(
        "--max-run-time-ms",
        type=float,
        default=defaults.max_run_time_ms,
        help="frames slower than this fail, as officially (200)",
    )
    lanes.add_argument("--no-run-time-limit", action="store_true", help="score every frame whatever its time")
    _lane_settings(lanes)
    _common(lanes, 1)  # the run time TuSimple scores is per frame: no batching
    culane = sub.add_parser(
        "culane",
        help="precision, recall and F1 of CULane's lane benchmark",
        epilog=f"examples:\n  {prog} culane --list list/test.txt --root CULane/ --weights lanenet.pth "
        f"--json f1.json\n  {prog} culane --list list/test.txt --root CULane/ --predictions preds/",
    )
    culane.add_argument("--list", type=Path, required=True, help="CULane list file: image paths under --root")
    culane.add_argument("--root", type=Path, required=True, help="folder the list's paths start from")
    culane.add_argument(
        "--predictions",
        type=Path,
        metavar="DIR",
        help="score the .lines.txt under DIR instead of running LaneNet",
    )
    culane.add_argument(
        "--save-predictions", type=Path, metavar="DIR", help="write LaneNet's lanes as .lines.txt under DIR"
    )
    culane_defaults = CulaneSettings()
    culane.add_argument(
        "--width",
        type=_positive_int,
        default=culane_defaults.width,
        help="lane width in pixels at 1640x590 (30, CULane's)",
    )
    culane.add_argument(
        "--iou",
        type=float,
        default=culane_defaults.iou_threshold,
        help="IoU a prediction needs to be a true positive (0.5, CULane's)",
    )
    _lane_settings(culane)
    _common(culane, 1)
    return parser


#: The job's settings the lane benchmarks take (they score the job's own lanes): its post-processing.
_JOB_SETTINGS = {"postproc": PostprocConfig}


def _lane_settings(parser: argparse.ArgumentParser) -> None:
    """The lanes scored: the job's, under its own post-processing flags (``--lane-method``), and how
    many of its lines."""
    add_settings(parser, _JOB_SETTINGS, "eval")
    parser.add_argument(
        "--keep-lines",
        type=int,
        default=EvaluationConfig().keep_lines,
        metavar="N",
        help="score at most N of the job's lines, those of most pixels (4, as LaneNet's own "
        "evaluation; 0 = all)",
    )


def _lanes_config(args: argparse.Namespace, **values: object) -> EvaluationConfig:
    """The evaluation's settings of a lane benchmark's command line."""
    postproc = _settings(PostprocConfig, **given(args, _JOB_SETTINGS)["postproc"])
    return _settings(EvaluationConfig, postproc=postproc, keep_lines=args.keep_lines or None, **values)


def _lane_model(args: argparse.Namespace, config: EvaluationConfig) -> LaneModel:
    """LaneNet and its clustering, the horizon the job's."""
    from evaluation.predict import LaneModel

    horizon = config.postproc.horizon_fraction
    return LaneModel(_inference_config(args, "lanenet_weights"), horizon_fraction=horizon)


def _settings(make: Callable[..., T], **values: object) -> T:
    """A settings object made from the command line's values; a value out of range is a usage error."""
    try:
        return make(**values)
    except ValueError as exc:  # the evaluation's own settings and the job's
        raise EvaluationUsageError(str(exc)) from None


def _inference_config(args: argparse.Namespace, field: str) -> InferenceConfig:
    extra = {field: args.weights} if args.weights is not None else {}
    return InferenceConfig(device=args.device, threads=args.threads, batch_size=args.batch_size, **extra)


def _progress(args: argparse.Namespace, what: str) -> Callable[[int, int], None] | None:
    if args.quiet:
        return None

    return ProgressLine(what).show


def _write_json(path: Path | None, data: dict[str, object]) -> None:
    if path is None:
        return
    try:
        path.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    except OSError as exc:
        raise EvaluationError(f"cannot write {path} ({exc.strerror or type(exc).__name__}).") from None


def run_cityscapes(args: argparse.Namespace) -> int:
    from evaluation.cityscapes_run import evaluate_folder
    from evaluation.predict import SegmentationModel
    from evaluation.tables import cityscapes_table

    config = _settings(EvaluationConfig, cityscapes_split=args.split)
    if args.save_predictions is not None:
        from evaluation.cityscapes_run import find_pairs, prediction_path

        pairs = find_pairs(args.root, config.cityscapes_split)[: args.limit]
        refuse_overwriting(
            [prediction_path(args.save_predictions, p.name) for p in pairs],
            [path for p in pairs for path in (p.image, p.gt)],
            "--save-predictions",
            "images and label files",
        )
    model = SegmentationModel(_inference_config(args, "enet_weights"))
    result = evaluate_folder(
        args.root,
        model,
        config,
        limit=args.limit,
        save_predictions=args.save_predictions,
        progress=_progress(args, "images"),
    )
    if result.n_images == 0:
        raise EvaluationError(
            f"no image of {args.root} could be evaluated (the first error: {result.errors[0][1]})"
        )
    title = f"Cityscapes {args.split}: ENet {model.info.path.name} on {model.device}"
    print(cityscapes_table(result, title))
    _write_json(args.json, {**result.to_dict(), "weights": str(model.info.path), "split": args.split})
    return 0


def run_tusimple(args: argparse.Namespace) -> int:
    from evaluation.tables import tusimple_table
    from evaluation.tusimple import score_predictions
    from evaluation.tusimple_files import read_labels, read_predictions, write_predictions

    limit = None if args.no_run_time_limit else args.max_run_time_ms
    config = _lanes_config(args, pixel_thresh=args.pixel_thresh, max_run_time_ms=limit)
    labels = read_labels(args.labels)[: args.limit]
    if args.save_predictions is not None:
        from evaluation.tusimple_files import find_image

        found = [] if args.root is None else [find_image(args.root, x, args.image_field) for x in labels]
        refuse_overwriting(
            [args.save_predictions],
            [*args.labels, *(i for i in found if i is not None)],
            "--save-predictions",
            "label files and images",
        )
    if args.predictions is not None:
        predictions = read_predictions(args.predictions)
        if args.limit is not None:
            keep = {label.raw_file for label in labels}
            predictions = [p for p in predictions if p.raw_file in keep]
        source = f"submission {args.predictions.name}"
    else:
        if args.root is None:
            raise EvaluationError(
                "give --root (the folder of the images) or --predictions (a submission file)."
            )
        if not args.root.is_dir():
            raise EvaluationError(f"{args.root} is not a folder.")
        from evaluation.tusimple_run import predict_labels

        model = _lane_model(args, config)
        predictions = predict_labels(
            labels, args.root, model, config, image_field=args.image_field, progress=_progress(args, "frames")
        )
        source = f"LaneNet {model.info.path.name} on {model.device}, batch {model.batch_size}"
    if args.save_predictions is not None:
        write_predictions(args.save_predictions, predictions)
    result = score_predictions(predictions, labels, config)
    untimed = None
    if limit is not None:
        untimed = score_predictions(predictions, labels, dataclasses.replace(config, max_run_time_ms=None))
    print(tusimple_table(result, f"TuSimple: {source}", untimed))
    data = result.to_dict()
    if untimed is not None:
        data["without_run_time_limit"] = {"accuracy": untimed.accuracy, "fp": untimed.fp, "fn": untimed.fn}
    _write_json(args.json, {**data, "source": source})
    return 0


def run_culane(args: argparse.Namespace) -> int:
    from evaluation.culane_files import read_list
    from evaluation.culane_run import evaluate_list
    from evaluation.tables import culane_table

    settings = _settings(CulaneSettings, width=args.width, iou_threshold=args.iou)
    config = _lanes_config(args)
    images = read_list(args.list)[: args.limit]
    if args.save_predictions is not None:
        from evaluation.culane_files import lines_path

        refuse_holding(args.save_predictions, args.root, "--save-predictions")
        listed = [args.root / image for image in images]
        read = [args.list, *listed, *map(lines_path, listed)]
        refuse_overwriting(
            [lines_path(args.save_predictions / image) for image in images],
            read,
            "--save-predictions",
            "list, images and label files",
        )
    model = None
    if args.predictions is not None:
        if not args.predictions.is_dir():
            raise EvaluationError(
                f"--predictions {shown(args.predictions)} is not a folder (of .lines.txt "
                "laid out as the dataset)."
            )
        source = f"predictions in {args.predictions}"
    else:
        model = _lane_model(args, config)
        source = f"LaneNet {model.info.path.name} on {model.device}, {config.postproc.lane_method} lanes"
    result = evaluate_list(
        images,
        args.root,
        model,
        config,
        settings,
        predictions=args.predictions,
        save_predictions=args.save_predictions,
        progress=_progress(args, "images"),
    )
    print(culane_table(result, f"CULane: {source}"))
    _write_json(args.json, {**result.to_dict(), "source": source, "lane_method": config.postproc.lane_method})
    return 0


def run_road(args: argparse.Namespace) -> int:
    from evaluation.road_labels import LabelSet, default_labels
    from evaluation.road_maps import MapMaker
    from evaluation.road_report import result_json, table, write_page
    from evaluation.road_run import job_folders, job_inputs, score_drive

    folders = job_folders(args.job_dir)
    labels_path = args.labels or default_labels(args.format, job_inputs(folders))
    if labels_path is None:
        raise EvaluationUsageError(f"give --labels (the {args.format} labels' folder or file)")
    labels = LabelSet(args.format, labels_path, pairs=args.pairs)
    matched: set[str] = set()
    drives, makers, paths = {}, [], {}
    shown_progress = None if args.quiet else ProgressLine("frames")
    done = [0]

    def progress(n: int) -> None:
        done[0] += n
        if shown_progress is not None:
            shown_progress.show(done[0])

    for folder in folders:
        name = folder.name
        score, maker = score_drive(
            folder,
            labels,
            lambda run, f=folder: MapMaker(run, f, args.rules, not args.stored_only),
            matched,
            progress,
        )
        drives[name], paths[name] = score, folder
        makers.append(maker)
    if shown_progress is not None:
        shown_progress.end()
    if not matched:
        raise EvaluationError(
            f"no frame of {shown(args.job_dir)} has a {args.format} label in {shown(labels_path)}: check "
            "--format and --labels (or --pairs for a bag's frames)."
        )
    specs = makers[0].specs
    result = result_json(labels.task, args.format, drives, specs, labels, matched)
    from reports.durable import write_bytes_durably

    try:
        write_bytes_durably(args.json, (json.dumps(result, indent=1, allow_nan=False) + "\n").encode())
        if args.html is not None:
            write_page(args.html, result, drives, specs, paths, labels)
    except OSError as exc:
        raise EvaluationError(f"cannot write {shown(args.json)} ({exc.strerror or exc}).") from None
    print(table(result))
    return 0


_RUNS = {"cityscapes": run_cityscapes, "tusimple": run_tusimple, "culane": run_culane, "road": run_road}


def main(argv: Sequence[str] | None = None, style: CommandStyle = LEGACY) -> int:
    """Entry point; returns the exit status (0 done, ``EXIT_CANNOT_RUN`` bad input (1 as
    ``python -m evaluation``, 3 as ``roadconf eval``), 2 bad arguments, 130 interrupted)."""
    args = build_parser(style.prog).parse_args(argv)
    try:
        return _RUNS[args.benchmark](args)
    except EvaluationUsageError as exc:
        style.fail(exc)
        return EXIT_USAGE
    except InferenceError as exc:
        style.fail(exc)
        return EXIT_CANNOT_RUN
    except KeyboardInterrupt:
        print(f"{style.prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
