"""Helpers of the job tests: small real networks, the command line, and comparing two jobs' outputs.

``small_checkpoints`` saves the shared ENet and LaneNet weights in our ``roadconf/v1`` format with a
small input size (both are fully convolutional), so a test drive of thousands of frames runs in
seconds with the real weights. ``job_outputs`` reads a finished job's ``frames.parquet`` and
``annotated.mcap`` into plain values that two jobs can be compared on: everything but how the run
went (``RUN_COLUMNS``: the wall-clock ``t_*_ms`` timings and the ``warm_up`` flag, in the Parquet and
inside ``T/stats``), which differ from run to run by nature.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import torch
from mcap.reader import make_reader

from inference.checkpoints import load_model, save_checkpoint
from reports.parquet_schema import RUN_COLUMNS, TIMING_COLUMNS

ROOT = Path(__file__).resolve().parents[1]


def small_checkpoints(shared: Path, folder: Path, size: tuple[int, int] = (64, 32)) -> tuple[Path, Path]:
    """The shared ENet and LaneNet weights as ``roadconf/v1`` files that run at ``size`` (width, height)."""
    paths = []
    for name, arch in (("enet_cityscapes", "enet"), ("lanenet_tusimple", "lanenet")):
        loaded = load_model(shared / "models" / f"{name}.pth", arch=arch)
        meta = replace(loaded.meta, preprocessing=replace(loaded.meta.preprocessing, input_size=size))
        paths.append(save_checkpoint(folder / f"{name}_{size[0]}x{size[1]}.pth", loaded.model, meta))
    return paths[0], paths[1]


def all_lanes_checkpoint(shared: Path, folder: Path, size: tuple[int, int] = (512, 256)) -> Path:
    """The shared LaneNet with its binary head made to call every pixel a lane (the pathological frame):
    the head's two classes get opposite weights on the (non-negative, ReLU) features."""
    loaded = load_model(shared / "models" / "lanenet_tusimple.pth", arch="lanenet")
    head = loaded.model.binary.head.conv.weight
    with torch.no_grad():
        magnitude = head.abs().mean()
        head[:, 0] = -magnitude
        head[:, 1] = magnitude
    meta = replace(loaded.meta, preprocessing=replace(loaded.meta.preprocessing, input_size=size))
    return save_checkpoint(folder / "lanenet_all_lanes.pth", loaded.model, meta)


#: The installed ``roadconf`` console script, beside this interpreter.
ROADCONF = Path(sys.executable).with_name("roadconf")


def roadconf(
    *args: object, env: dict | None = None, timeout: float = 300, cwd: Path | None = None
) -> subprocess.CompletedProcess:
    """``roadconf ARGS`` as the user runs it (from the project's root, or ``cwd``)."""
    return subprocess.run(
        [str(ROADCONF), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd or ROOT,
        env={**os.environ, **(env or {})},
    )


def run_cli(*args: Any, timeout: float = 300) -> subprocess.CompletedProcess:
    """``run_batch.py ARGS`` as the user runs it."""
    return subprocess.run(
        [sys.executable, str(ROOT / "run_batch.py"), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


#: The shared CULane frames (two 1640x590 frames with their .lines.txt).
CULANE = "frames/more/culane"
#: The shared real TuSimple clip (20 frames, 1280x720, and its label.json).
TUSIMPLE_CLIP_DIR = "frames/tusimple/clip_0601_1494452927854312215"


def clip_folder(shared: Path, folder: Path, frames: int) -> Path:
    """An image folder of the shared clip's first ``frames`` frames (1.jpg ...), made in ``folder``."""
    folder.mkdir(parents=True)
    for i in range(1, frames + 1):
        shutil.copy(shared / TUSIMPLE_CLIP_DIR / f"{i}.jpg", folder / f"{i}.jpg")
    return folder


#: ``run_batch.main`` with the command line's arguments, after making call ``n`` of one function run an
#: action first (a SIGKILL, an input renamed...): for moments too short to hit from outside.
_ON_CALL = """
import functools, importlib, os, signal, sys
sys.path.insert(0, {root!r})
owner = importlib.import_module({module!r})
for part in {owners!r}:
    owner = getattr(owner, part)
original, calls = getattr(owner, {name!r}), [0]
@functools.wraps(original)
def hooked(*args, **kwargs):
    calls[0] += 1
    if calls[0] == {n}:
        {action}
    return original(*args, **kwargs)
setattr(owner, {name!r}, hooked)
import run_batch
sys.exit(run_batch.main(sys.argv[1:]))
"""


def on_call_driver(target: str, n: int, action: str) -> str:
    """Python source for ``python -c``: run_batch, with the one-line statement ``action`` run on call
    ``n`` of ``target`` (``"package.module:Class.method"`` or ``"package.module:function"``)."""
    module, path = target.split(":")
    *owners, name = path.split(".")
    return _ON_CALL.format(root=str(ROOT), module=module, owners=owners, name=name, n=n, action=action)


def landed_units(out_dir: Path) -> int:
    """How many units of work ``out_dir/progress.json`` lists as landed (0 before it exists)."""
    try:
        done = json.loads((out_dir / "progress.json").read_text())["done"]
    except (OSError, ValueError, KeyError):
        return 0
    return sum(end - first for first, end in done)


def one_sentence(stderr: str) -> str:
    """The single error line of a failed run (asserting there is exactly one, and no traceback)."""
    assert "Traceback" not in stderr, stderr
    lines = [line for line in stderr.strip().splitlines() if line.startswith("run_batch.py: error:")]
    assert len(lines) == 1, stderr
    return lines[0]


@dataclass(frozen=True)
class JobOutputs:
    """A job's outputs as comparable values (see the module docstring)."""

    rows: list[dict[str, Any]]
    timings_present: list[tuple[bool, ...]]
    channels: list[tuple[str, str, str, str]]
    messages: list[tuple[str, int, int, int, bytes | dict[str, Any]]]
    parquet_row_groups: list[int]


def _stats_without_timings(data: bytes) -> dict[str, Any]:
    values = json.loads(data)
    return {k: v for k, v in values.items() if k not in RUN_COLUMNS}


def job_outputs(out_dir: Path) -> JobOutputs:
    """Read ``frames.parquet`` and ``annotated.mcap`` of a finished job."""
    frames = pq.ParquetFile(out_dir / "frames.parquet")
    table = frames.read()
    timings = table.select(list(TIMING_COLUMNS)).to_pylist()
    present = [tuple(row[c] is not None for c in TIMING_COLUMNS) for row in timings]
    rows = table.drop_columns(list(RUN_COLUMNS)).to_pylist()
    groups = [frames.metadata.row_group(i).num_rows for i in range(frames.metadata.num_row_groups)]
    messages = []
    with open(out_dir / "annotated.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        schemas = summary.schemas
        channels = [
            (c.topic, c.message_encoding, schemas[c.schema_id].name, schemas[c.schema_id].encoding)
            for _, c in sorted(summary.channels.items())
        ]
        for _, channel, message in reader.iter_messages(log_time_order=False):  # as stored in the file
            data: bytes | dict[str, Any] = message.data
            if channel.topic.endswith("/stats"):
                data = _stats_without_timings(message.data)
            messages.append((channel.topic, message.log_time, message.publish_time, message.sequence, data))
    return JobOutputs(rows, present, channels, messages, groups)


def assert_same_outputs(got: JobOutputs, want: JobOutputs) -> None:
    """Row for row and message for message the same, timings aside (with a readable first difference)."""
    assert len(got.rows) == len(want.rows), (len(got.rows), len(want.rows))
    for i, (a, b) in enumerate(zip(got.rows, want.rows, strict=True)):
        assert a == b, f"row {i}: {a['topic']} #{a['frame_index']} vs {b['topic']} #{b['frame_index']}"
    assert got.timings_present == want.timings_present
    assert got.parquet_row_groups == want.parquet_row_groups
    assert got.channels == want.channels
    assert len(got.messages) == len(want.messages), (len(got.messages), len(want.messages))
    for i, (a, b) in enumerate(zip(got.messages, want.messages, strict=True)):
        assert a == b, f"message {i} differs: {a[:4]} vs {b[:4]}"


def install_plugin(site: Path, module: str, source: str, entry_points: str) -> Path:
    """``site`` made a folder holding an installed plug-in package, as ``pip install`` leaves one: the
    module ``module`` (its ``source``) and its ``.dist-info`` with ``entry_points`` (the text of an
    ``entry_points.txt``); put ``site`` on ``PYTHONPATH`` to install it."""
    (site / f"{module}.py").write_text(textwrap.dedent(source))
    info = site / f"{module}-1.0.dist-info"
    info.mkdir()
    name = module.replace("_", "-")
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(entry_points)
    (info / "RECORD").write_text("")
    return site


def culane_layout(shared: Path, root: Path) -> tuple[Path, Path]:
    """The shared CULane frames laid out under ``root`` as CULane is (a driver folder), with a list as
    CULane's: (the root, the list)."""
    folder = root / "driver_100_30frame" / "clip.MP4"
    folder.mkdir(parents=True)
    names = sorted(p.stem for p in (shared / CULANE).glob("*.jpg"))
    for name in names:
        shutil.copy(shared / CULANE / f"{name}.jpg", folder / f"{name}.jpg")
        shutil.copy(shared / CULANE / f"{name}.lines.txt", folder / f"{name}.lines.txt")
    listed = root / "test.txt"
    listed.write_text("".join(f"/driver_100_30frame/clip.MP4/{name}.jpg\n" for name in names))
    return root, listed
