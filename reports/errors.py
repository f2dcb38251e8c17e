"""Exceptions of the reports package: each carries one human sentence, never a traceback for the user."""

from __future__ import annotations


class ReportsError(Exception):
    """An output could not be written or read; the message says why in one sentence."""


class RecordError(ReportsError, ValueError):
    """A ``FrameRecord`` was built with inconsistent or malformed fields (a bug in the caller)."""


class OutputReadError(ReportsError):
    """An output file (Parquet, MCAP, run.json) is missing or is not what this package writes."""
