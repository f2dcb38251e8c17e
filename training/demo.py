"""The demo checkpoints: ENet and LaneNet trained by this package on generated road scenes, in minutes.

``train_demo(out_dir)`` renders a pool of ``random_scene`` frames at 1280x720 through the camera path
of the batch job (Bayer mosaic, ingest's demosaic, the runner's resize to 256x128), trains ENet (the
19 Cityscapes train ids; the generator draws 10 of them) and LaneNet on it with ``loop.train``, and
writes ``enet_demo.pth`` and ``lanenet_demo.pth`` (``roadconf/v1``, float16 weights) and
``demo_training.json`` (settings, times, held-out metrics). It then scores both on held-out scenes
(seeds the pool does not use) through the runner: ENet's road IoU and mIoU, and the TuSimple
accuracy / FP / FN of the lanes the runner's clustering finds (``evaluation``).

Both networks run at 256x128: small enough to train on a 2-core CPU in minutes, big enough for a
road and its lane lines. Training uses one CPU thread by default: on a machine shared with other
jobs, two OpenMP threads on two busy cores ran ~10x slower per step than one.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from evaluation.cityscapes import evaluate_pairs
from evaluation.config import EvaluationConfig
from evaluation.job_lanes import instances_to_lanes
from evaluation.tusimple import TusimpleLabel, TusimplePrediction, score_predictions
from inference.config import InferenceConfig
from inference.meta import ENET, LANENET
from inference.runner import NetworkRunner
from synthetic import random_scene, render_frame
from training.config import TrainConfig
from training.errors import TrainError
from training.loop import train
from training.sources import resize_label
from training.synthetic_data import SyntheticLanes, SyntheticSegmentation, camera_path, render_pool

ENET_NAME = "enet_demo.pth"
LANENET_NAME = "lanenet_demo.pth"
REPORT_NAME = "demo_training.json"
POOL_STAMP = "pool.sha256"
NETWORK_SIZE = (256, 128)
RENDER_SIZE = (1280, 720)
#: Pool scenes are ``random_scene(TRAIN_SEED0 + i)``, held-out ones ``random_scene(HELDOUT_SEED0 + i)``.
TRAIN_SEED0 = 1_000
HELDOUT_SEED0 = 500_000
#: Lane-line truth thickness the pool is rendered with (at 720 rows): ~3 px once resized to 128 rows.
TRUTH_LINE_PX_720 = 17.0


def demo_configs(
    work: Path, enet_steps: int, lanenet_steps: int, threads: int | None, seed: int, progress: bool
) -> tuple[TrainConfig, TrainConfig]:
    """The two training runs of the demo (ENet: 128x128 crops of the 256x128 frames, rescaled 0.75-1.5x)."""
    common = {
        "input_size": NETWORK_SIZE,
        "batch_size": 8,
        "lr": 2e-3,
        "seed": seed,
        "threads": threads,
        "device": "cpu",
        "checkpoint_every": 100,
        "weights_dtype": "float16",
        "progress": progress,
        "resume": True,
    }
    enet = TrainConfig(
        task=ENET,
        out_dir=work / ENET,
        steps=enet_steps,
        crop_min=128,
        crop_max=128,
        crop_stages=1,
        scale_range=(0.75, 1.5),
        rotation_deg=5.0,
        **common,
    )
    lanenet = TrainConfig(
        task=LANENET,
        out_dir=work / LANENET,
        steps=lanenet_steps,
        lane_scale_range=(0.9, 1.1),
        lane_rotation_deg=3.0,
        dim_range=(0.6, 1.0),
        **common,
    )
    return enet, lanenet


@dataclass(frozen=True)
class HeldOut:
    """Held-out scenes as the batch job sees them (after the camera path), with their truth at 1280x720."""

    images: list[np.ndarray]
    class_maps: list[np.ndarray]
    labels: list[TusimpleLabel]


def render_heldout(
    count: int, first_seed: int = HELDOUT_SEED0, size: tuple[int, int] = RENDER_SIZE
) -> HeldOut:
    """``count`` scenes no demo checkpoint was trained on."""
    images, class_maps, labels = [], [], []
    for i in range(count):
        frame = render_frame(random_scene(first_seed + i), size)
        images.append(camera_path(frame.bgr, bayer=True))
        class_maps.append(frame.class_map)
        labels.append(
            TusimpleLabel(
                f"heldout/{first_seed + i}",
                tuple(tuple(float(x) for x in lane) for lane in frame.lanes),
                tuple(float(r) for r in frame.h_samples),
                {},
            )
        )
    return HeldOut(images, class_maps, labels)


def evaluate_demo(enet: Path, lanenet: Path, heldout: HeldOut, threads: int | None = 1) -> dict[str, object]:
    """Road IoU and mIoU of ENet, and the TuSimple scores of LaneNet + clustering, on held-out scenes."""
    runner = NetworkRunner(
        InferenceConfig(enet_weights=enet, lanenet_weights=lanenet, device="cpu", threads=threads)
    )
    pairs, predictions = [], []
    road_inter = road_union = 0
    for image, classes, label in zip(heldout.images, heldout.class_maps, heldout.labels, strict=True):
        (out,) = runner.run([image])
        truth = resize_label(classes, out.enet_trainids.shape[::-1])
        pairs.append((out.enet_trainids, truth))
        road, road_truth = out.enet_road, truth == 0
        road_inter += int((road & road_truth).sum())
        road_union += int((road | road_truth).sum())
        lanes = instances_to_lanes(out.lanenet_instances, out.image_size, label.h_samples)
        predictions.append(
            TusimplePrediction(label.raw_file, tuple(tuple(map(float, lane)) for lane in lanes), 0.0)
        )
    segmentation = evaluate_pairs(pairs)
    lanes = score_predictions(predictions, heldout.labels, EvaluationConfig(max_run_time_ms=None))
    present = {k: round(v, 4) for k, v in segmentation.class_iou.items() if not np.isnan(v)}
    return {
        "frames": len(heldout.images),
        "size": list(heldout.images[0].shape[1::-1]),
        "road_iou": round(road_inter / max(road_union, 1), 4),
        "miou_of_drawn_classes": round(segmentation.miou, 4),
        "class_iou": present,
        "tusimple_accuracy": round(lanes.accuracy, 4),
        "tusimple_fp": round(lanes.fp, 4),
        "tusimple_fn": round(lanes.fn, 4),
    }


def _check_pool(work: Path, fingerprint: str) -> None:
    """Kept training states go on only with the very pool they were trained on."""
    stamp = work / POOL_STAMP
    if stamp.exists() and stamp.read_text().strip() != fingerprint:
        raise TrainError(
            f"the training states in {work} were trained on other scenes than the generator draws now; "
            "remove that folder or give another --work."
        )
    work.mkdir(parents=True, exist_ok=True)
    stamp.write_text(fingerprint + "\n")


def _say(message: str) -> None:
    print(message, flush=True)


@dataclass(frozen=True)
class DemoResult:
    enet: Path
    lanenet: Path
    report: dict[str, object]


def train_demo(
    out_dir: str | Path,
    *,
    frames: int = 360,
    enet_steps: int = 600,
    lanenet_steps: int = 500,
    heldout_frames: int = 24,
    threads: int | None = 1,
    seed: int = 0,
    work_dir: str | Path | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
) -> DemoResult:
    """Render the pool, train both networks, write the two demo checkpoints and the report into ``out_dir``.

    ``work_dir`` keeps the training states (and makes an interrupted demo resumable); by default a
    temporary folder is used and removed.
    """
    log = log or _say
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    temporary = work_dir is None
    work = Path(tempfile.mkdtemp(prefix="demo_train_")) if temporary else Path(work_dir)  # type: ignore[arg-type]
    try:
        if threads is not None:
            torch.set_num_threads(threads)
        t0 = time.perf_counter()
        bar = tqdm(total=frames, desc="render scenes", unit="frame", disable=not progress)
        pool = render_pool(
            frames,
            TRAIN_SEED0,
            RENDER_SIZE,
            NETWORK_SIZE,
            truth_line_px_720=TRUTH_LINE_PX_720,
            progress=lambda _: bar.update(1),
        )
        bar.close()
        render_s = time.perf_counter() - t0
        log(f"rendered {frames} scenes at {RENDER_SIZE[0]}x{RENDER_SIZE[1]} in {render_s:.0f} s")
        _check_pool(work, pool.fingerprint())
        enet_cfg, lane_cfg = demo_configs(work, enet_steps, lanenet_steps, threads, seed, progress)
        enet_run = train(enet_cfg, SyntheticSegmentation(pool))
        enet_loss = enet_run.mean_loss(-20, None)
        log(f"ENet: {enet_run.step} steps in {enet_run.seconds:.0f} s, loss {enet_loss:.3f}")
        lane_run = train(lane_cfg, SyntheticLanes(pool))
        lane_loss = lane_run.mean_loss(-20, None)
        log(f"LaneNet: {lane_run.step} steps in {lane_run.seconds:.0f} s, loss {lane_loss:.3f}")
        enet_path = Path(shutil.copyfile(enet_run.checkpoint, out / ENET_NAME))
        lane_path = Path(shutil.copyfile(lane_run.checkpoint, out / LANENET_NAME))
        t1 = time.perf_counter()
        metrics = evaluate_demo(enet_path, lane_path, render_heldout(heldout_frames), threads)
        log(
            f"held-out: road IoU {metrics['road_iou']:.3f}, mIoU {metrics['miou_of_drawn_classes']:.3f}, "
            f"TuSimple accuracy {metrics['tusimple_accuracy']:.3f} (FP {metrics['tusimple_fp']:.3f}, "
            f"FN {metrics['tusimple_fn']:.3f})"
        )
        report = {
            "command": f"python -m training demo --out {out} --frames {frames} "
            f"--enet-steps {enet_steps} --lanenet-steps {lanenet_steps} --seed {seed}",
            "pool": {
                "frames": frames,
                "scenes": f"random_scene({TRAIN_SEED0} .. {TRAIN_SEED0 + frames - 1})",
                "render_size": list(RENDER_SIZE),
                "network_size": list(NETWORK_SIZE),
                "camera_path": "bayer_rggb8 mosaic + ingest demosaic + cv2.INTER_LINEAR resize",
                "truth_line_px_720": TRUTH_LINE_PX_720,
                "render_seconds": round(render_s, 1),
                "sha256": pool.fingerprint(),
            },
            ENET: {
                "steps": enet_run.step,
                "seconds": round(enet_run.seconds, 1),
                "final_loss": round(enet_run.mean_loss(-20, None), 4),
                "settings": enet_cfg.result_settings(),
            },
            LANENET: {
                "steps": lane_run.step,
                "seconds": round(lane_run.seconds, 1),
                "final_losses": {
                    k: round(lane_run.mean_loss(-20, None, k), 4)
                    for k in ("loss", "dice", "var", "dist", "reg")
                },
                "settings": lane_cfg.result_settings(),
            },
            "heldout": {
                "scenes": f"random_scene({HELDOUT_SEED0} .. {HELDOUT_SEED0 + heldout_frames - 1})",
                "seconds": round(time.perf_counter() - t1, 1),
                **metrics,
            },
            "threads": torch.get_num_threads(),
            "torch": torch.__version__,
        }
        (out / REPORT_NAME).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
        return DemoResult(enet_path, lane_path, report)
    finally:
        if temporary:
            shutil.rmtree(work, ignore_errors=True)
