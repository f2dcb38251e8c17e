"""Errors of the evaluation commands: one clear sentence for the user, never a traceback."""

from __future__ import annotations

from inference.errors import InferenceError


class EvaluationError(InferenceError, ValueError):
    """Bad evaluation input: a missing or malformed dataset folder, label file, prediction or setting."""


class EvaluationUsageError(EvaluationError):
    """Arguments that must not be run as given (a destination that would overwrite the labels): the
    command line's usage status."""
