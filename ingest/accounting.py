"""Exactly one frame per selected image message of a unit of work, whatever the reader does.

Ingest promises a frame (decoded, or a record of its error) for every selected message of a unit;
``Drive.batches`` holds the reader to it without trusting it: an index the reader skipped becomes a
``read_error`` frame in its place, and an index it returns twice, out of order or from outside the
unit raises ``AccountingError`` (a bug, never a silently wrong table).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator

from common import status
from ingest.frame import Frame, WorkUnit
from ingest.selection import selected


class AccountingError(Exception):
    """The reader returned a frame that does not belong where it came (one sentence, names it)."""


def missing_frame(unit: WorkUnit, index: int, log_time_ns: int) -> Frame:
    """The record of a selected message the reader never returned."""
    return Frame(
        source=unit.source,
        topic=unit.topic,
        index=index,
        log_time_ns=log_time_ns,
        status=status.READ_ERROR,
        error=f"message {index} of {unit.topic} was not returned by the reader",
    )


def account_frames(
    frames: Iterable[Frame], unit: WorkUnit, every: int, record_time_ns: Callable[[int], int]
) -> Iterator[Frame]:
    """``frames`` of ``unit`` with every selected index present once, in index order.

    ``record_time_ns(index)`` gives a message's record time (from the index) for the frames that are
    made up for skipped messages.
    """
    expected = selected(unit.start, unit.stop, every)
    want = iter(expected)
    nxt = next(want, None)
    for frame in frames:
        if frame.source != unit.source or frame.topic != unit.topic or frame.index not in expected:
            raise AccountingError(
                f"the reader returned message {frame.index} of {frame.topic} in {frame.source} "
                f"for the unit {unit.topic} [{unit.start}, {unit.stop}) of {unit.source}"
            )
        if nxt is None or frame.index < nxt:
            raise AccountingError(
                f"the reader returned message {frame.index} of {frame.topic} twice or out of order"
            )
        while nxt is not None and nxt < frame.index:
            yield missing_frame(unit, nxt, record_time_ns(nxt))
            nxt = next(want, None)
        yield frame
        nxt = next(want, None)
    while nxt is not None:
        yield missing_frame(unit, nxt, record_time_ns(nxt))
        nxt = next(want, None)
