"""Errors of the inference package: each carries one clear sentence for the user, never a traceback."""

from __future__ import annotations


class InferenceError(Exception):
    """Base of every error this package raises on purpose (bad checkpoint, bad image, bad setting)."""


class CheckpointError(InferenceError):
    """A checkpoint that is missing, unreadable, untrusted, of an unknown format or of the wrong model."""


class ImageError(InferenceError, ValueError):
    """An image that cannot be fed to the networks (not an HxWx3 uint8 array, or empty)."""


class ConfigError(InferenceError, ValueError):
    """An inference setting that cannot be honoured (unknown device, CUDA asked for but absent, ...).

    Also a ``ValueError``, so code that validates settings generically catches it.
    """
