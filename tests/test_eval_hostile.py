"""The evaluators never overwrite what they read, and hostile labels, paths, settings and images are one
sentence or one frame's error, never a traceback (issue 37)."""

from __future__ import annotations

import json
import os
import shutil
import struct
import zlib
from pathlib import Path

import pytest

from testkit.job_support import culane_layout, roadconf

TUSIMPLE = "frames/tusimple/clip_0601_1494452927854312215"


@pytest.fixture()
def culane_root(shared, tmp_path) -> tuple[Path, Path]:
    return culane_layout(shared, tmp_path / "culane")


@pytest.fixture()
def tusimple_root(shared, tmp_path) -> tuple[Path, Path]:
    root = tmp_path / "clip"
    shutil.copytree(shared / TUSIMPLE, root)
    labels = tmp_path / "label.json"
    shutil.move(root / "label.json", labels)
    return root, labels


def _one_sentence(done, status: int) -> str:
    assert done.returncode == status, (done.returncode, done.stderr)
    assert "Traceback" not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    return lines[0]


def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_culane_predictions_are_never_saved_over_the_labels(culane_root, tmp_path):
    root, listed = culane_root
    before = _snapshot(root)
    for destination in (root, root.parent):  # the root itself, and a folder holding it
        done = roadconf("eval", "culane", "--list", listed, "--root", root, "--save-predictions", destination)
        said = _one_sentence(done, 2)
        assert f"--save-predictions {destination} is or holds the dataset's folder" in said
    assert _snapshot(root) == before
    # scored against itself the labels are perfect; nothing the refused runs did changed that
    done = roadconf("eval", "culane", "--list", listed, "--root", root, "--predictions", root)
    assert "(TP 7, FP 0, FN 0)" in done.stdout
    missing = roadconf("eval", "culane", "--list", listed, "--root", root, "--predictions", "/nonexistent")
    assert "--predictions /nonexistent is not a folder" in _one_sentence(missing, 3)


def test_tusimple_predictions_are_never_saved_over_the_labels(tusimple_root):
    root, labels = tusimple_root
    before = labels.read_bytes()
    done = roadconf("eval", "tusimple", "--labels", labels, "--root", root, "--save-predictions", labels)
    assert f"--save-predictions would overwrite {labels}" in _one_sentence(done, 2)
    image = root / "20.jpg"
    done = roadconf("eval", "tusimple", "--labels", labels, "--root", root, "--save-predictions", image)
    assert "one of the label files and images" in _one_sentence(done, 2)
    assert labels.read_bytes() == before


def test_tusimple_saves_a_submission_whole_and_an_unwritable_one_is_one_sentence(tusimple_root, tmp_path):
    _, labels = tusimple_root
    raw_file = json.loads(labels.read_text())["raw_file"]
    submission = tmp_path / "sub.json"
    submission.write_text(json.dumps({"raw_file": raw_file, "lanes": [], "run_time": 5}) + "\n")
    saved = tmp_path / "saved.json"
    done = roadconf(
        "eval",
        "tusimple",
        "--labels",
        labels,
        "--predictions",
        submission,
        "--save-predictions",
        saved,
        "--quiet",
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(saved.read_text())["raw_file"] == raw_file
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    (tmp_path / "a-file").write_text("")
    done = roadconf(
        "eval",
        "tusimple",
        "--labels",
        labels,
        "--predictions",
        submission,
        "--save-predictions",
        tmp_path / "a-file" / "saved.json",
        "--quiet",
    )
    assert "cannot write" in _one_sentence(done, 3)


@pytest.mark.parametrize(
    ("text", "said"),
    [
        (
            '{"lanes": ' + "[" * 100_000 + "]" * 100_000 + ', "h_samples": [1], "raw_file": "a"}',
            "nested too deep",
        ),
        ('{"lanes": [], "h_samples": [' + "9" * 400 + '], "raw_file": "a"}', "must be a list of numbers"),
    ],
)
def test_hostile_tusimple_labels_are_one_sentence(tmp_path, text, said):
    labels = tmp_path / "labels.json"
    labels.write_text(text + "\n")
    done = roadconf("eval", "tusimple", "--labels", labels, "--predictions", labels)
    assert said in _one_sentence(done, 3)


def test_hostile_paths_and_settings_are_one_sentence(culane_root, tmp_path):
    root, listed = culane_root
    long_path = tmp_path / ("d" * 5000) / "labels.json"
    done = roadconf("eval", "tusimple", "--labels", long_path, "--predictions", long_path)
    said = _one_sentence(done, 3)
    assert "does not exist or is not a file" in said and len(said) < 400
    done = roadconf(
        "eval", "culane", "--list", listed, "--root", root, "--predictions", root, "--width", 100000
    )
    assert "lane width must be at most 1640 pixels" in _one_sentence(done, 2)


def _png_header_only(width: int, height: int) -> bytes:
    """A PNG that declares ``width``×``height`` and holds one byte of data (what a decoder would allocate
    all of before it finds out)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    chunks = chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0")) + chunk(b"IEND", b"")
    return b"\x89PNG\r\n\x1a\n" + chunks


def test_images_too_big_or_cut_short_are_frames_with_their_error(shared, culane_root, tmp_path):
    root, listed = culane_root
    folder = root / "driver_100_30frame" / "clip.MP4"
    (folder / "huge.png").write_bytes(_png_header_only(30000, 30000))
    jpeg = (folder / "00600.jpg").read_bytes()
    (folder / "cut.jpg").write_bytes(jpeg[: len(jpeg) // 2])
    for name in ("huge", "cut"):
        shutil.copy(folder / "00600.lines.txt", folder / f"{name}.lines.txt")
    listed.write_text(
        listed.read_text() + "/driver_100_30frame/clip.MP4/huge.png\n/driver_100_30frame/clip.MP4/cut.jpg\n"
    )
    out = tmp_path / "f1.json"
    done = roadconf(
        "eval",
        "culane",
        "--list",
        listed,
        "--root",
        root,
        "--weights",
        shared / "models/lanenet_tusimple.pth",
        "--json",
        out,
        "--threads",
        2,
        "--quiet",
    )
    assert done.returncode == 0, done.stderr
    frames = {Path(f["image"]).name: f for f in json.loads(out.read_text())["frames"]}
    assert "over the limit" in frames["huge.png"]["error"]
    assert "cut short" in frames["cut.jpg"]["error"]
    assert not frames["00600.jpg"]["error"] and not frames["00720.jpg"]["error"]


def test_no_temporary_file_is_left_where_predictions_are_saved(culane_root, tmp_path):
    root, listed = culane_root
    preds = tmp_path / "preds"
    done = roadconf(
        "eval",
        "culane",
        "--list",
        listed,
        "--root",
        root,
        "--save-predictions",
        preds,
        "--quiet",
        "--threads",
        2,
    )
    assert done.returncode == 0, done.stderr
    written = sorted(str(p.relative_to(preds)) for p in preds.rglob("*") if p.is_file())
    assert written == [f"driver_100_30frame/clip.MP4/{n}.lines.txt" for n in ("00600", "00720")]
    assert os.access(preds, os.W_OK)
