"""Hostile situations a careful user tried (issue 13), each once broken: an input that vanishes or
shrinks under the job, an ``--out`` inside an input, size checks that a crafted header slipped past,
non-UTF-8 file names, absurd time windows, damaged checkpoints, inputs given twice by other paths,
signals during start-up, and ``run.json``'s durability.

The job runs as the user runs it (``run_batch.py`` in a process) where the moment matters: the input
is changed on the Nth call of a function inside the job (``testkit.job_support.on_call_driver``).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

import run_batch
from inference.checkpoints import load_model, save_checkpoint
from inference.errors import CheckpointError
from testkit.bagmaker import ImageStream, tusimple_clip, write_ros1_bag
from testkit.job_support import (
    ROOT,
    assert_same_outputs,
    job_outputs,
    on_call_driver,
    one_sentence,
    run_cli,
    small_checkpoints,
)

UNIT_FRAMES = 4
LAND = "job.drive_job:DriveJob.land"


@pytest.fixture(scope="module")
def weights(shared, tmp_path_factory) -> tuple[Path, Path]:
    return small_checkpoints(shared, tmp_path_factory.mktemp("weights"), size=(128, 64))


@pytest.fixture(scope="module")
def clip(shared) -> list[np.ndarray]:
    return tusimple_clip(shared, size=(160, 90))


def _folder(path: Path, frames: list[np.ndarray]) -> Path:
    path.mkdir(parents=True)
    for i, frame in enumerate(frames, start=1):  # not cv2.imwrite: it crashes on a name not UTF-8
        (path / f"{i}.jpg").write_bytes(cv2.imencode(".jpg", frame)[1].tobytes())
    return path


def _args(weights: tuple[Path, Path], *inputs: Path, out: Path) -> list[str]:
    return [
        *map(str, inputs),
        "--out",
        str(out),
        "--enet-weights",
        str(weights[0]),
        "--lanenet-weights",
        str(weights[1]),
        "--unit-frames",
        str(UNIT_FRAMES),
        "--threads",
        "1",
        "--quiet",
    ]


def _run_driver(driver: str, args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", driver, *args], cwd=ROOT, capture_output=True, text=True, timeout=300
    )


# -- 1. an input that vanishes or shrinks under the job is a stop, resumable -------------------------


def test_an_image_folder_renamed_mid_run_stops_the_job_and_resume_finishes_it(tmp_path, clip, weights):
    drive = _folder(tmp_path / "drive", clip[:16])
    reference = tmp_path / "reference"
    assert run_cli(*_args(weights, drive, out=reference)).returncode == 0
    out, away = tmp_path / "out", tmp_path / "elsewhere"
    rename = f"os.rename({str(drive)!r}, {str(away)!r})"
    run = _run_driver(on_call_driver(LAND, 2, rename), _args(weights, drive, out=out))
    assert run.returncode == run_batch.EXIT_STOPPED, run.stderr
    sentence = one_sentence(run.stderr)
    assert "changed while the job read it" in sentence and "is gone" in sentence, sentence
    assert "--resume" in sentence
    assert not (out / "run.json").exists()  # not a finished job
    os.rename(away, drive)  # put back as it was
    resumed = run_cli(*_args(weights, drive, out=out), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert_same_outputs(job_outputs(out), job_outputs(reference))
    assert set(job_outputs(out).rows[i]["status"] for i in range(16)) == {"ok"}


def test_a_bag_cut_short_mid_run_stops_the_job_and_resume_finishes_it(tmp_path, clip, weights):
    one_frame = clip[0].nbytes  # a chunk per two frames: what is cut is not in memory already
    bag = write_ros1_bag(
        tmp_path / "drive.bag", [ImageStream("/cam", clip[:20], "bgr8")], chunk_threshold=2 * one_frame
    )
    reference = tmp_path / "reference"
    assert run_cli(*_args(weights, bag, out=reference)).returncode == 0
    original, times = bag.read_bytes(), bag.stat()
    out = tmp_path / "out"
    cut = f"os.truncate({str(bag)!r}, {len(original) // 3})"
    run = _run_driver(on_call_driver(LAND, 2, cut), _args(weights, bag, out=out))
    assert run.returncode == run_batch.EXIT_STOPPED, run.stderr
    sentence = one_sentence(run.stderr)
    assert f"shrank from {len(original)}" in sentence, sentence
    bag.write_bytes(original)  # restored from a backup, with its times
    os.utime(bag, ns=(times.st_atime_ns, times.st_mtime_ns))
    resumed = run_cli(*_args(weights, bag, out=out), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert_same_outputs(job_outputs(out), job_outputs(reference))


def test_files_unreadable_from_the_start_are_still_rows(tmp_path, clip, weights):
    """The stop is for inputs that change: a file that was broken when the job began is a row."""
    drive = _folder(tmp_path / "drive", clip[:6])
    (drive / "3.jpg").write_bytes(b"\xff\xd8 not a jpeg at all")
    out = tmp_path / "out"
    run = run_cli(*_args(weights, drive, out=out))
    assert run.returncode == 0, run.stderr
    statuses = [row["status"] for row in job_outputs(out).rows]
    assert statuses == ["ok", "ok", "decode_error", "ok", "ok", "ok"]


# -- 2. an --out inside an input folder ----------------------------------------------------------------


def test_an_out_inside_the_input_folder_resumes(tmp_path, clip, weights):
    drive = _folder(tmp_path / "drive", clip[:12])
    out = drive / "results"
    killed = _run_driver(
        on_call_driver(LAND, 2, "os.kill(os.getpid(), signal.SIGKILL)"), _args(weights, drive, out=out)
    )
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    resumed = run_cli(*_args(weights, drive, out=out), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    again = run_cli(*_args(weights, drive, out=out), "--resume")
    assert again.returncode == 0, again.stderr
    assert len(job_outputs(out).rows) == 12


# -- 3. sizes read from every header before decoding, with no scan limit ------------------------------


def _jpeg_with_padding(frame: np.ndarray, padding: int, declare: tuple[int, int] | None = None) -> bytes:
    """A real JPEG with ``padding`` bytes of comment segments before its frame header, which then
    declares ``declare`` (width, height) if given."""
    data = bytearray(cv2.imencode(".jpg", frame)[1].tobytes())
    segments = b"".join(b"\xff\xfe\xff\xff" + bytes(0xFFFD) for _ in range(padding // 0xFFFF + 1))
    data[2:2] = segments
    if declare is not None:
        at = data.index(b"\xff\xc0")
        data[at + 5 : at + 9] = declare[1].to_bytes(2, "big") + declare[0].to_bytes(2, "big")
    return bytes(data)


def test_a_jpeg_frame_header_after_a_megabyte_of_padding_is_read(clip):
    from ingest.decode import decode_image_file
    from ingest.errors import FrameError
    from ingest.image_header import jpeg_size

    honest = _jpeg_with_padding(clip[0], 1_100_000)
    assert len(honest) > 1 << 20 and jpeg_size(honest) == (160, 90)
    image, _ = decode_image_file(honest)
    np.testing.assert_array_equal(image, cv2.imdecode(np.frombuffer(honest, np.uint8), cv2.IMREAD_COLOR))
    bomb = _jpeg_with_padding(clip[0], 1_100_000, declare=(20000, 20000))
    assert jpeg_size(bomb) == (20000, 20000)
    with pytest.raises(FrameError, match="JPEG image of 20000x20000 is over the limit") as refused:
        decode_image_file(bomb)
    assert refused.value.status == "bad_size"
    stray = bytearray(cv2.imencode(".jpg", clip[0])[1].tobytes())
    at = stray.index(b"\xff\xc0")
    stray[at:at] = b"\x00\x13"  # stray bytes before the frame header: libjpeg skips them, so do we
    assert jpeg_size(bytes(stray)) == (160, 90)


def _tiff_declaring(frame: np.ndarray, width: int, height: int) -> bytes:
    data = bytearray(cv2.imencode(".tiff", frame)[1].tobytes())
    order = "little" if data[:2] == b"II" else "big"
    ifd = int.from_bytes(data[4:8], order)
    for k in range(int.from_bytes(data[ifd : ifd + 2], order)):
        entry = ifd + 2 + 12 * k
        tag = int.from_bytes(data[entry : entry + 2], order)
        kind = int.from_bytes(data[entry + 2 : entry + 4], order)
        if tag in (256, 257):
            value = (width if tag == 256 else height).to_bytes(2 if kind == 3 else 4, order)
            data[entry + 8 : entry + 8 + len(value)] = value
    return bytes(data)


def test_every_format_of_an_image_folder_has_its_size_read_first(clip):
    from ingest.decode import decode_image_file
    from ingest.errors import FrameError
    from ingest.image_header import declared_size, image_kind

    frame = clip[0]
    kinds = {
        ".webp": "webp",
        ".tiff": "tiff",
        ".bmp": "bmp",
        ".ppm": "pnm",
        ".pgm": "pnm",
        ".png": "png",
        ".jpg": "jpeg",
    }
    for suffix, kind in kinds.items():
        pixels = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if suffix == ".pgm" else frame
        data = cv2.imencode(suffix, pixels)[1].tobytes()
        assert image_kind(data) == kind, suffix
        assert declared_size(kind, data) == (160, 90), suffix
        decode_image_file(data)  # and they decode
    lossless = cv2.imencode(".webp", frame, [cv2.IMWRITE_WEBP_QUALITY, 101])[1].tobytes()
    assert declared_size("webp", lossless) == (160, 90)
    # 16383 x 16383 in a WebP header of a few hundred bytes: refused before libwebp allocates 800 MB
    bits = (16383 - 1) | ((16383 - 1) << 14)
    bomb = b"RIFF" + (100).to_bytes(4, "little") + b"WEBPVP8L" + (90).to_bytes(4, "little") + b"\x2f"
    bomb += bits.to_bytes(4, "little") + bytes(86)
    with pytest.raises(FrameError, match="WEBP image of 16383x16383 is over the limit"):
        decode_image_file(bomb)
    with pytest.raises(FrameError, match="TIFF image of 20000x20000 is over the limit"):
        decode_image_file(_tiff_declaring(frame, 20000, 20000))
    sun_raster = cv2.imencode(".ras", frame)[1].tobytes()  # OpenCV reads it; we do not read its size
    with pytest.raises(FrameError, match="not an image of a kind we read") as refused:
        decode_image_file(sun_raster)
    assert refused.value.status == "decode_error"


def _stored_masks_job(tmp_path: Path, weights, clip) -> Path:
    drive = _folder(tmp_path / "drive", clip[:3])
    out = tmp_path / "job"
    assert run_cli(*_args(weights, drive, out=out)).returncode == 0
    return out


def _with_mask(out: Path, dest: Path, row: int, column: str, png: bytes) -> Path:
    """A copy of a job's outputs whose row ``row`` holds ``png`` as its ``column``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    shutil.copytree(out, dest)
    table = pq.read_table(out / "frames.parquet")
    values = table.column(column).to_pylist()
    values[row] = png
    table = table.set_column(table.schema.get_field_index(column), column, pa.array(values, pa.binary()))
    pq.write_table(table, dest / "frames.parquet")
    return dest


def test_stored_masks_of_the_wrong_size_or_declaring_a_bomb_become_error_rows(tmp_path, weights, clip):
    import pyarrow.parquet as pq

    out = _stored_masks_job(tmp_path, weights, clip)
    tiny = cv2.imencode(".png", np.ones((3, 7), np.uint8))[1].tobytes()
    huge = bytearray(cv2.imencode(".png", np.ones((8, 8), np.uint8))[1].tobytes())
    huge[16:24] = (20000).to_bytes(4, "big") * 2  # IHDR: 20000 x 20000, a few bytes of data
    cases = {
        "tiny": ("enet_road_png", tiny, "bad_size", "7x3, not the 128x64"),
        "bomb": ("lanenet_instances_png", bytes(huge), "bad_size", "declares 20000x20000"),
    }
    for name, (column, png, kind, words) in cases.items():
        source = _with_mask(out, tmp_path / name, 1, column, png)
        again = tmp_path / f"{name}_again"
        run = run_cli("--rerun-fusion", source, "--out", again, "--quiet")
        assert run.returncode == 0, run.stderr
        rows = pq.read_table(again / "frames.parquet", columns=["status", "error"]).to_pylist()
        assert [r["status"] for r in rows] == ["ok", kind, "ok"], (name, rows)
        assert words in rows[1]["error"] and column.removesuffix("_png") in rows[1]["error"], rows[1]


# -- 4. file names that are not UTF-8 --------------------------------------------------------------------


def test_a_drive_whose_path_is_not_utf8_is_stored_losslessly(tmp_path, clip, weights):
    import duckdb
    import pyarrow.parquet as pq

    drive = Path(os.fsdecode(bytes(tmp_path) + b"/drive_\xff\xfe"))
    _folder(drive, clip[:6])
    Path(drive, os.fsdecode(b"7_\xe9.jpg")).write_bytes(b"\xff\xd8 broken")  # a bad file, named in Latin-1
    out = tmp_path / "out"
    args = [os.fsencode(a) for a in _args(weights, drive, out=out)]
    command = [os.fsencode(sys.executable), os.fsencode(ROOT / "run_batch.py")]
    kill = on_call_driver(LAND, 1, "os.kill(os.getpid(), signal.SIGKILL)")
    killed = _run_driver(kill, _args(weights, drive, out=out))
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    resumed = subprocess.run([*command, *args, b"--resume"], cwd=ROOT, capture_output=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr.decode(errors="replace")
    table = pq.read_table(out / "frames.parquet", columns=["source", "source_bytes", "status", "error"])
    rows = table.to_pylist()
    assert len(rows) == 7 and [r["status"] for r in rows] == ["ok"] * 6 + ["decode_error"]
    assert {r["source"] for r in rows} == {str(tmp_path) + "/drive_\\xff\\xfe"}
    assert {r["source_bytes"] for r in rows} == {os.fsencode(drive)}
    assert "7_\\xe9.jpg" in rows[6]["error"]
    query = f"select count(*) from '{out / 'frames.parquet'}' where source like '%drive_%'"
    [(n,)] = duckdb.sql(query).fetchall()
    assert n == 7
    assert (out / "report.html").read_text(encoding="utf-8")  # valid UTF-8 throughout
    run = json.loads((out / "run.json").read_text(encoding="utf-8"))
    assert run["inputs"][0]["path"].endswith("/drive_\\xff\\xfe")
    from reports.parquet_reader import iter_masks

    assert {m.source for m in iter_masks(out / "frames.parquet")} == {str(drive)}  # the path it was


# -- 5. absurd time windows ------------------------------------------------------------------------------


@pytest.mark.parametrize("flag", [["--start", "nan"], ["--end", "inf"], ["--start", "1e300"], ["--end=-inf"]])
def test_non_finite_time_windows_are_usage_errors(tmp_path, clip, capsys, flag):
    drive = _folder(tmp_path / "drive", clip[:2])
    with pytest.raises(SystemExit) as exit_:
        run_batch.main([str(drive), "--out", str(tmp_path / "out"), *flag])
    assert exit_.value.code == run_batch.EXIT_USAGE
    err = capsys.readouterr().err
    assert "Traceback" not in err and "seconds from 0 to" in err, err


# -- 6. damaged checkpoints ------------------------------------------------------------------------------


def _damaged(weights: Path, folder: Path, damage) -> Path:
    loaded = load_model(weights)
    meta = damage(loaded.model, loaded.meta)
    return save_checkpoint(folder / f"damaged_{weights.name}", loaded.model, meta)


TENSOR = "stem.stage1.blocks.0.middle.conv.weight"


def test_a_checkpoint_with_nan_weights_is_refused_naming_the_tensor(tmp_path, weights, clip):
    def nan_weights(model, meta):
        with torch.no_grad():
            model.state_dict()[TENSOR][0, 0, 0, 0] = float("nan")
        return meta

    bad = _damaged(weights[0], tmp_path, nan_weights)
    with pytest.raises(CheckpointError, match=f"'{TENSOR}' holds 1 NaN"):
        load_model(bad)
    drive = _folder(tmp_path / "drive", clip[:2])
    run = run_cli(*_args((bad, weights[1]), drive, out=tmp_path / "out"))
    assert run.returncode == run_batch.EXIT_CANNOT_RUN
    assert "NaN or infinite" in one_sentence(run.stderr)


NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize("field, value", [("mean", (NAN, 1, 1)), ("std", (1, INF, 1)), ("scale", NAN)])
def test_a_checkpoint_with_nan_normalisation_is_refused(tmp_path, weights, field, value):
    from dataclasses import replace

    def bad_normalisation(model, meta):
        return replace(meta, preprocessing=replace(meta.preprocessing, **{field: value}))

    with pytest.raises(CheckpointError, match=f"normalisation {field} .* not finite"):
        load_model(_damaged(weights[1], tmp_path, bad_normalisation))


# -- 7. the same input twice, signals while starting, run.json's durability -------------------------------


def test_the_same_bag_through_a_symlink_or_another_spelling_is_refused(tmp_path, clip, weights, capsys):
    bag = write_ros1_bag(tmp_path / "drive.bag", [ImageStream("/cam", clip[:2], "bgr8")])
    link = tmp_path / "link.bag"
    link.symlink_to(bag)
    spelled = tmp_path / "sub" / ".." / "drive.bag"
    (tmp_path / "sub").mkdir()
    for other in (link, spelled):
        code = run_batch.main([str(bag), str(other), "--out", str(tmp_path / f"out_{other.name}")])
        assert code == run_batch.EXIT_CANNOT_RUN
        sentence = one_sentence(capsys.readouterr().err)
        assert f"{other} is given twice (as {bag}, by another path)" in sentence, sentence


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("after_s", [0.25, 0.7, 1.2])
def test_a_signal_while_starting_ends_with_one_sentence_and_130(tmp_path, clip, weights, signum, after_s):
    """Imports, checkpoints, the model cache: wherever start-up is when the signal comes (the drive is
    long enough that the job is still running at the latest moment)."""
    drive = _folder(tmp_path / "drive", clip * 10)
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "run_batch.py"), *_args(weights, drive, out=tmp_path / "out")],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(after_s)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == run_batch.EXIT_INTERRUPTED, err
    assert "Traceback" not in err and "interrupted" in err, err


def test_run_json_is_synced_to_the_disk_before_and_after_its_rename(tmp_path, monkeypatch):
    from reports.run_json import write_run_json

    synced: list[str] = []
    real_fsync = os.fsync

    def watching_fsync(fd: int) -> None:
        synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", watching_fsync)
    path = write_run_json(tmp_path / "run.json", {"frames": {"total": 1}})
    assert len(synced) == 2, synced
    temporary, folder = synced
    assert Path(temporary).parent == tmp_path and Path(temporary).name != "run.json"
    assert folder == str(tmp_path)
    assert path.read_text().startswith("{")


def test_the_shared_checkpoints_pass_the_value_checks(shared):
    """The finite-value check refuses damage, not the real weights."""
    for name in ("enet_cityscapes.pth", "lanenet_tusimple.pth"):
        assert load_model(shared / "models" / name).model is not None
