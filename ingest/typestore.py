"""Message types for deserializing image messages, from the definitions a bag carries.

Bags embed their message definitions (ROS1 always, ROS2 MCAP and recent sqlite3 bags too); those are
used so a bag is read as it was written. Where a definition is missing or cannot be parsed, the
stock ROS1 Noetic or ROS2 types of ``rosbags`` stand in.
"""

from __future__ import annotations

from collections.abc import Iterable

from rosbags.interfaces import MessageDefinitionFormat
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

_IDL_SEPARATOR = "=" * 80 + "\n"


def _definition_types(fmt: MessageDefinitionFormat, text: str, msgtype: str) -> dict:
    if fmt == MessageDefinitionFormat.MSG:
        return dict(get_types_from_msg(text, msgtype))
    types: dict = {}
    if text.startswith(f"{_IDL_SEPARATOR}IDL: "):
        for part in text.split(_IDL_SEPARATOR)[1:]:
            types.update(get_types_from_idl(part.split("\n", 1)[1]))
    else:
        types.update(get_types_from_idl(text))
    return types


def build_typestore(definitions: Iterable[tuple[str, MessageDefinitionFormat, str]], ros1: bool) -> Typestore:
    """A typestore for ``(msgtype, definition format, definition text)`` triples of image topics."""
    wanted: set[str] = set()
    types: dict = {}
    try:
        for msgtype, fmt, text in definitions:
            wanted.add(msgtype)
            if fmt == MessageDefinitionFormat.NONE or not text.strip():
                return stock_typestore(ros1)
            types.update(_definition_types(fmt, text, msgtype))
        store = get_typestore(Stores.EMPTY)
        store.register(types)
    except Exception:  # an unparsable definition: the stock types read standard images
        return stock_typestore(ros1)
    return store if wanted <= set(store.types) else stock_typestore(ros1)


def stock_typestore(ros1: bool) -> Typestore:
    """The types ``rosbags`` ships for ROS1 Noetic or the latest ROS2 (imported on first use: slow)."""
    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.LATEST)
