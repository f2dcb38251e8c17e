"""Errors of the post-processing stage; each carries one human sentence."""

from __future__ import annotations


class PostprocError(ValueError):
    """Base class of every error raised by ``postproc``."""


class PostprocInputError(PostprocError):
    """A mask given to post-processing is not what it should be (shape, dtype, emptiness)."""


class PostprocConfigError(PostprocError):
    """A post-processing setting is out of range."""
