"""Errors of the labelling loop: one clear sentence for the user, never a traceback."""

from __future__ import annotations


class LabellingError(ValueError):
    """A job that cannot be exported, or a label file that cannot be read back (exit 3)."""
