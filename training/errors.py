"""Errors of the training commands: one clear sentence for the user, never a traceback."""

from __future__ import annotations

from inference.errors import InferenceError


class TrainError(InferenceError, ValueError):
    """Bad training input: a missing or malformed dataset folder, an unusable setting, a state that
    cannot be resumed."""
