"""Which frames are worth a person's time, from the job's rows alone (pure):

- ``disagreement``: the frames whose algorithms agree least (``agreement_min``, lowest first);
- ``worst``: the failed frames, then those over the lane limit (``--max-lanes``), then the lowest
  agreement;
- ``every:N``: every N-th frame, in the table's order.

Ties keep the table's order. Each chosen frame carries why it was chosen.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

DISAGREEMENT, WORST, EVERY = "disagreement", "worst", "every"
CHOICES = (DISAGREEMENT, WORST, f"{EVERY}:N")


@dataclass(frozen=True, slots=True)
class Selection:
    kind: str
    every: int = 0

    def __str__(self) -> str:
        return f"{EVERY}:{self.every}" if self.kind == EVERY else self.kind


def parse_selection(text: str) -> Selection:
    """``--select``'s value (argparse's ``type``)."""
    kind, _, n = text.partition(":")
    if kind in (DISAGREEMENT, WORST) and not n:
        return Selection(kind)
    if kind == EVERY and n.isdigit() and 0 < int(n) <= 10**9:
        return Selection(EVERY, int(n))
    raise argparse.ArgumentTypeError(
        f"expected one of {', '.join(CHOICES)} (N a positive integer), got {text!r}"
    )


def _agreement(row: Mapping[str, Any]) -> float | None:
    value = row.get("agreement_min")
    return None if row.get("status") != "ok" or value is None else float(value)


def select_frames(
    rows: Sequence[Mapping[str, Any]], selection: Selection, count: int
) -> list[tuple[int, str]]:
    """Up to ``count`` rows (their positions in ``rows``) and why each was chosen."""
    if selection.kind == EVERY:
        return [(i, f"every {selection.every}th frame") for i in range(0, len(rows), selection.every)][:count]
    by_agreement = sorted(
        ((a, i) for i, row in enumerate(rows) if (a := _agreement(row)) is not None), key=lambda t: t
    )
    lowest = [(i, f"agreement {a:.3f}") for a, i in by_agreement]
    if selection.kind == DISAGREEMENT:
        return lowest[:count]
    failed = [(i, f"failed: {row.get('status')}") for i, row in enumerate(rows) if row.get("status") != "ok"]
    over = [
        (i, "over the lane limit")
        for i, row in enumerate(rows)
        if row.get("status") == "ok" and row.get("over_lane_limit")
    ]
    out, seen = [], set()
    for i, why in (*failed, *over, *lowest):
        if i not in seen:
            seen.add(i)
            out.append((i, why))
    return out[:count]


__all__ = ["CHOICES", "DISAGREEMENT", "EVERY", "WORST", "Selection", "parse_selection", "select_frames"]
