"""A label file's JSON read whole under guard: a missing, huge, non-UTF-8, malformed or absurdly
nested file is one sentence (``LabellingError``), never a traceback."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from labelling.errors import LabellingError
from reports.text import shown

#: The largest label file read (an export of thousands of frames' polygons is a few hundred MB).
MAX_BYTES = 1 << 30


def read_json(path: Path, what: str) -> Any:
    """The JSON document of ``path`` (``what`` names it in messages: "the COCO file")."""
    try:
        if not path.is_file():
            raise LabellingError(f"{what} {shown(path)} does not exist or is not a file.")
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise LabellingError(f"{what} {shown(path)} is {size:,} bytes, more than a label file holds.")
        data = path.read_bytes()
    except (OSError, ValueError) as exc:
        if isinstance(exc, LabellingError):
            raise
        raise LabellingError(f"{what} {shown(path)} cannot be read ({type(exc).__name__}).") from None
    try:
        return json.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise LabellingError(f"{what} {shown(path)} is not UTF-8 text.") from None
    except json.JSONDecodeError as exc:
        raise LabellingError(f"{what} {shown(path)} is not JSON ({exc.msg} at line {exc.lineno}).") from None
    except RecursionError:
        raise LabellingError(f"{what} {shown(path)} is nested too deep to be a label file.") from None
    except ValueError:  # an integer of thousands of digits
        raise LabellingError(f"{what} {shown(path)} holds a number of thousands of digits.") from None


def number(value: Any) -> bool:
    """Whether ``value`` is a finite JSON number (not a bool)."""
    try:
        return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(float(value))
    except OverflowError:
        return False


def count(value: Any) -> bool:
    """Whether ``value`` is a non-negative JSON integer."""
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


__all__ = ["MAX_BYTES", "count", "number", "read_json"]
