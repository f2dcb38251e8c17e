"""Text as the outputs hold it. A Linux path is any bytes; Python's ``str`` of one that is not UTF-8
holds lone surrogates (PEP 383's ``surrogateescape``), which Parquet, JSON and HTML, all UTF-8, cannot
hold. Every text an output writes goes through ``display_text``: each such byte becomes ``\\xNN``. Where
the exact bytes matter (a row's source path), they are kept beside it as well (``raw_bytes``).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any


def display_text(text: str) -> str:
    """``text`` as valid Unicode: a byte that is not UTF-8 (a surrogate escape) shown as ``\\xNN``."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        try:
            return text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
        except UnicodeEncodeError:  # a surrogate that does not stand for a byte
            return text.encode("utf-8", "backslashreplace").decode("utf-8")
    return text


def shown(path: object, limit: int = 120) -> str:
    """A path (or any text) as a message names it: valid Unicode, cut to ``limit`` characters."""
    text = display_text(str(path))
    return text if len(text) <= limit else text[:limit] + "…"


def display_values(value: Any) -> Any:
    """``value`` (JSON-like: dicts, lists, strings...) with every string, keys too, ``display_text``."""
    if isinstance(value, str):
        return display_text(value)
    if isinstance(value, Mapping):
        return {display_values(k): display_values(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [display_values(v) for v in value]
    return value


def raw_bytes(path: str) -> bytes | None:
    """The bytes of a path that is not UTF-8 (what ``os.fsdecode`` gives back the ``str`` from), or
    ``None`` for one that is (its text says it exactly)."""
    return None if display_text(path) == path else os.fsencode(path)
