"""TuSimple's JSON-lines files: label files (``label_data_*.json``, ``test_label.json``) and
submissions (one line per frame: ``raw_file``, ``lanes``, ``run_time`` in ms), read with one clear
sentence for anything malformed, and the image of a label found under a dataset root.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path, PurePosixPath

from evaluation.destinations import write_atomically
from evaluation.errors import EvaluationError
from evaluation.text_files import is_file, read_text
from evaluation.tusimple import TusimpleLabel, TusimplePrediction


def _json_lines(path: Path) -> list[tuple[int, dict[str, object]]]:
    text = read_text(path)
    rows: list[tuple[int, dict[str, object]]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            raise EvaluationError(f"{path} line {number} is not JSON ({exc.msg}).") from None
        except RecursionError:
            raise EvaluationError(f"{path} line {number} is nested too deep to be a TuSimple line.") from None
        if not isinstance(row, dict):
            raise EvaluationError(f"{path} line {number} is not a JSON object.")
        rows.append((number, row))
    if not rows:
        raise EvaluationError(f"{path} holds no JSON lines.")
    return rows


def _finite(value: object) -> bool:
    try:
        return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(float(value))
    except OverflowError:  # an integer of hundreds of digits
        return False


def _numbers(value: object, where: str, what: str) -> tuple[float, ...]:
    if not isinstance(value, list) or not all(_finite(v) for v in value):
        raise EvaluationError(f"{where}: {what} must be a list of numbers.")
    return tuple(float(v) for v in value)


def _lanes(value: object, where: str, rows: int | None) -> tuple[tuple[float, ...], ...]:
    if not isinstance(value, list):
        raise EvaluationError(f"{where}: 'lanes' must be a list of lanes.")
    lanes = tuple(_numbers(lane, where, "each lane") for lane in value)
    for lane in lanes:
        if rows is not None and len(lane) != rows:
            raise EvaluationError(f"{where}: a lane has {len(lane)} points for {rows} h_samples rows.")
    return lanes


def _raw_file(row: dict[str, object], where: str) -> str:
    raw = row.get("raw_file")
    if not isinstance(raw, str) or not raw:
        raise EvaluationError(f"{where}: 'raw_file' is missing or not a path.")
    return raw


def read_labels(paths: Sequence[str | Path]) -> list[TusimpleLabel]:
    """Every label line of the given files, in order; raises ``EvaluationError`` on a malformed one."""
    labels: list[TusimpleLabel] = []
    for path in map(Path, paths):
        for number, row in _json_lines(path):
            where = f"{path} line {number}"
            for key in ("lanes", "h_samples", "raw_file"):
                if key not in row:
                    raise EvaluationError(f"{where} lacks '{key}', so it is not a TuSimple label.")
            h_samples = _numbers(row["h_samples"], where, "'h_samples'")
            if not h_samples:
                raise EvaluationError(f"{where}: 'h_samples' is empty.")
            lanes = _lanes(row["lanes"], where, len(h_samples))
            extra = {k: v for k, v in row.items() if k not in ("lanes", "h_samples", "raw_file")}
            labels.append(TusimpleLabel(_raw_file(row, where), lanes, h_samples, extra))
    return labels


def read_predictions(path: str | Path) -> list[TusimplePrediction]:
    """A submission file: one JSON line per frame with ``raw_file``, ``lanes`` and ``run_time`` (ms)."""
    path = Path(path)
    predictions: list[TusimplePrediction] = []
    for number, row in _json_lines(path):
        where = f"{path} line {number}"
        for key in ("raw_file", "lanes", "run_time"):
            if key not in row:
                raise EvaluationError(
                    f"{where} lacks '{key}' (a submission line needs raw_file, lanes, run_time)."
                )
        run_time = row["run_time"]
        if not _finite(run_time):
            raise EvaluationError(f"{where}: 'run_time' must be a number of milliseconds.")
        error = row.get("error", "")
        predictions.append(
            TusimplePrediction(
                _raw_file(row, where),
                _lanes(row["lanes"], where, None),
                float(run_time),
                error if isinstance(error, str) else str(error),
            )
        )
    return predictions


def write_predictions(path: str | Path, predictions: Sequence[TusimplePrediction]) -> Path:
    """Write a submission file the official script reads (plus ``error`` on frames that failed)."""
    path = Path(path)
    lines = []
    for pred in predictions:
        row: dict[str, object] = {
            "raw_file": pred.raw_file,
            "lanes": [[round(x) for x in lane] for lane in pred.lanes],
            "run_time": round(pred.run_time_ms, 3),
        }
        if pred.error:
            row["error"] = pred.error
        lines.append(json.dumps(row))
    return write_atomically(path, ("\n".join(lines) + "\n").encode("utf-8"))


def find_image(root: Path, label: TusimpleLabel, image_field: str = "raw_file") -> Path | None:
    """The image of ``label`` under ``root``: ``ROOT/<image_field path>``, else that path with its
    leading folders dropped one at a time (``clips/0601/123/20.jpg``, then ``0601/123/20.jpg``, ...,
    ``20.jpg``), so that ``root`` may also be a folder inside the dataset, e.g. one clip's folder.
    None when no candidate exists."""
    value = label.raw_file if image_field == "raw_file" else label.extra.get(image_field)
    if not isinstance(value, str) or not value:
        return None
    parts = PurePosixPath(value.replace("\\", "/")).parts
    parts = tuple(p for p in parts if p not in ("/", ".."))
    for start in range(len(parts)):
        candidate = root.joinpath(*parts[start:])
        if is_file(candidate):
            return candidate
    return None
