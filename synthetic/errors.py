"""The exception of the synthetic drive generator: a bad request, told in one sentence."""

from __future__ import annotations

from ingest.errors import IngestError


class SyntheticError(IngestError):
    """A generator request that makes no sense (no frames, an image too small, a folder that is missing, ...).

    Its text is one sentence meant to be printed as is; it is an ``IngestError`` so callers that already
    report ingest problems report these the same way.
    """
