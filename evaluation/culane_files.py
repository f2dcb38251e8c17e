"""CULane's files: the list of a split (one image path per line, relative to the dataset root, as in
``list/test.txt``; a train list's further columns are ignored) and each image's ``.lines.txt`` beside
it (one lane per line, ``x y`` pairs), read with one clear sentence for anything malformed; and a
prediction written in that same format, in a folder laid out as the dataset."""

from __future__ import annotations

import math
from pathlib import Path, PurePosixPath

from evaluation.culane import Lane
from evaluation.destinations import write_atomically
from evaluation.errors import EvaluationError
from evaluation.text_files import is_file, read_text, shown


def read_list(path: Path) -> list[str]:
    """The image paths of a CULane list file, relative to the dataset root ('/' prefix dropped)."""
    images = []
    for number, line in enumerate(read_text(path).splitlines(), start=1):
        if not line.strip():
            continue
        image = line.split()[0].lstrip("/")
        if ".." in PurePosixPath(image).parts:
            raise EvaluationError(f"{path} line {number}: {image} goes outside the dataset root.")
        images.append(image)
    if not images:
        raise EvaluationError(f"{path} lists no image.")
    return images


def lines_path(image: Path) -> Path:
    """The ``.lines.txt`` of an image: beside it, the image's suffix replaced."""
    return image.with_suffix(".lines.txt")


def read_lanes(path: Path) -> list[Lane]:
    """The lanes of one ``.lines.txt`` (``EvaluationError`` when missing or malformed)."""
    if not is_file(path):
        raise EvaluationError(f"no lane file {shown(path)}.")
    lanes: list[Lane] = []
    for number, line in enumerate(read_text(path).splitlines(), start=1):
        if not line.strip():
            continue
        try:
            values = [float(v) for v in line.split()]
        except ValueError:
            raise EvaluationError(f"{path} line {number} is not numbers.") from None
        if len(values) % 2 or not all(math.isfinite(v) for v in values):
            raise EvaluationError(f"{path} line {number} is not x y pairs of finite numbers.")
        lanes.append(list(zip(values[::2], values[1::2], strict=True)))
    return lanes


def write_lanes(path: Path, lanes: list[Lane]) -> None:
    """One ``.lines.txt`` (CULane's format: ``x y`` pairs, one lane per line), its folders made, written
    whole or not at all."""
    text = "".join(" ".join(f"{x:.2f} {y:g}" for x, y in lane) + "\n" for lane in lanes)
    write_atomically(path, text.encode("utf-8"))
