"""Errors of ``roadconf compare``: one clear sentence for the user, never a traceback."""

from __future__ import annotations


class CompareError(ValueError):
    """Runs that cannot be compared (not finished, over different drives, unreadable): exit 3."""
