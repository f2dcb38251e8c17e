"""Errors of the fusion stage; each carries one human sentence."""

from __future__ import annotations


class FusionError(ValueError):
    """Base class of every error raised by ``fusion`` (the batch job records it against the frame)."""


class FusionInputError(FusionError):
    """What was given to fusion for a frame is unusable (bad mask, clashing algorithm names, ...)."""


class FusionConfigError(FusionError):
    """A fusion setting is out of range."""
