"""Protobuf schemas for MCAP: a message type's ``FileDescriptorSet`` with all its dependencies.

MCAP's protobuf profile stores a schema as a serialized ``google.protobuf.FileDescriptorSet`` holding the
message's .proto file and every file it imports, so a reader (Foxglove, ``protobufjs``) can decode the
messages without the generated code.
"""

from __future__ import annotations

from google.protobuf.descriptor import FileDescriptor
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from google.protobuf.message import Message


def file_descriptor_set(message_type: type[Message]) -> bytes:
    """Serialized ``FileDescriptorSet`` of ``message_type``: imported files first, its own file last."""
    fds = FileDescriptorSet()
    seen: set[str] = set()

    def add(fd: FileDescriptor) -> None:
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        fd.CopyToProto(fds.file.add())

    add(message_type.DESCRIPTOR.file)
    return fds.SerializeToString()
