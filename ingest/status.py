"""The small set of status kinds a ``Frame`` can carry.

Every image message of a selected topic comes out as exactly one ``Frame``: ``OK`` with pixels, or one
of the kinds below with ``image=None`` and an ``error`` text saying what was wrong.
"""

from __future__ import annotations

OK = "ok"
"""Decoded; ``Frame.image`` is BGR uint8."""

BAD_MESSAGE = "bad_message"
"""The message bytes do not deserialize as their declared type (truncated or garbled record)."""

BAD_ENCODING = "bad_encoding"
"""Unknown or unsupported raw encoding or compressed format (e.g. ``32FC1``, ``compressedDepth``)."""

BAD_SIZE = "bad_size"
"""Width, height, step and data length disagree (data shorter than height x step, zero size, ...) or
the image is over ``IngestConfig.max_pixels``."""

DECODE_ERROR = "decode_error"
"""A compressed payload, image file or video frame that the decoder rejects (broken JPEG/PNG, ...)."""

READ_ERROR = "read_error"
"""The container failed before this message could be read (corrupt chunk in an indexed bag, a video
shorter than its header says); the message is known only from the index."""

ALL = (OK, BAD_MESSAGE, BAD_ENCODING, BAD_SIZE, DECODE_ERROR, READ_ERROR)
