"""The job the lane benchmarks weigh their steps against: the real TuSimple clip three times over (60
frames at 1280x720) through ``run_batch.py`` with the real checkpoints and default settings."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[1]
CLIP = "frames/tusimple/clip_0601_1494452927854312215"


def clip_folder(shared: Path, folder: Path, times: int = 3) -> Path:
    """``folder`` made an image folder of the real clip ``times`` over (001.jpg to 060.jpg for three;
    at most 49)."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = sorted((shared / CLIP).glob("*.jpg"), key=lambda p: int(p.stem))
    for rep in range(times):
        for p in paths:
            shutil.copy(p, folder / f"{rep * 20 + int(p.stem):03d}.jpg")
    return folder


def mask_labels(frames: Path, folder: Path) -> Path:
    """``folder`` made a ``mask`` label set of ``frames``: a 1280x720 PNG per image, its lower half road
    and its top 80 rows ignored (their content does not change what scoring costs)."""
    folder.mkdir()
    label = np.zeros((720, 1280), np.uint8)
    label[360:] = 255
    label[:80] = 128
    for image in frames.glob("*.jpg"):
        cv2.imwrite(str(folder / f"{image.stem}.png"), label)
    return folder


def clip_job(shared: Path) -> tuple[float, pa.Table]:
    """The job's steady frame time in ms (its run.json) and its ``frames.parquet``."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = clip_folder(shared, Path(tmp) / "clip")
        out = Path(tmp) / "out"
        subprocess.run(
            [
                sys.executable,
                str(ROOT / "run_batch.py"),
                str(folder),
                "--out",
                str(out),
                "--quiet",
                "--enet-weights",
                str(shared / "models/enet_cityscapes.pth"),
                "--lanenet-weights",
                str(shared / "models/lanenet_tusimple.pth"),
            ],
            check=True,
        )
        run = json.loads((out / "run.json").read_text())
        return 1000.0 / run["timing"]["steady_frames_per_s"], pq.read_table(out / "frames.parquet")


def instance_maps(table: pa.Table, column: str = "lanenet_instances_png") -> list[np.ndarray]:
    """LaneNet's instance map of every row of the job's table (or another of its PNG maps: ENet's
    road, ``enet_road_png``)."""
    return [
        cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_UNCHANGED)
        for b in table.column(column).to_pylist()
    ]
