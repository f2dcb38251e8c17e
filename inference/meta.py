"""What a checkpoint says about its model, next to the weights: architecture, layout, classes,
pre-processing; and where the weights came from (``ModelInfo``). No torch here.

With this, running a model never depends on remembering how it was trained (torchvision's ``Weights``
idea): ``inference.models.build_model(meta)`` gives the right module and ``meta.preprocessing`` the
right input.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from inference.errors import CheckpointError
from inference.preprocess import Preprocessing
from inference.variant import ENetVariant

#: The two networks, by the name every part of the project knows them by (a checkpoint's ``arch``, a
#: timing stage, run.json's checkpoints, the algorithms named after them).
ENET = "enet"
LANENET = "lanenet"
ARCHS = {ENET: "ENet", LANENET: "LaneNet"}

#: Cityscapes' 19 train ids, in order (road = 0).
CITYSCAPES_CLASSES = (
    "road",
    "sidewalk",
    "building",
    "wall",
    "fence",
    "pole",
    "traffic light",
    "traffic sign",
    "vegetation",
    "terrain",
    "sky",
    "person",
    "rider",
    "car",
    "truck",
    "bus",
    "train",
    "motorcycle",
    "bicycle",
)
#: LaneNet's binary branch: class 1 marks lane-line pixels.
LANE_CLASSES = ("background", "lane")


@dataclass(frozen=True, slots=True)
class ModelMeta:
    """Everything needed to build and feed a model, besides its weights.

    ``class_names`` are ENet's classes or LaneNet's binary classes; ``embedding_dim`` is LaneNet's
    embedding size (0 for ENet); ``source_format`` names the checkpoint format it was read from.
    """

    arch: str
    variant: ENetVariant
    class_names: tuple[str, ...]
    preprocessing: Preprocessing
    embedding_dim: int = 0
    source_format: str = "roadconf/v1"

    @property
    def num_classes(self) -> int:
        return len(self.class_names)

    @property
    def arch_name(self) -> str:
        return ARCHS.get(self.arch, self.arch)

    def to_dict(self) -> dict[str, Any]:
        """Plain types (a model cache keeps it next to the built model)."""
        return {
            "arch": self.arch,
            "variant": self.variant.to_dict(),
            "class_names": list(self.class_names),
            **self.preprocessing.to_dict(),
            "embedding_dim": self.embedding_dim,
            "source_format": self.source_format,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ModelMeta:
        return cls(
            str(data["arch"]),
            ENetVariant.from_dict(data["variant"]),
            tuple(data["class_names"]),
            Preprocessing.from_dict(data),
            int(data["embedding_dim"]),
            str(data["source_format"]),
        )

    def class_index(self, name: str) -> int:
        """The argmax index of class ``name`` (e.g. ENet's "road"); ``CheckpointError`` when it has none."""
        try:
            return self.class_names.index(name)
        except ValueError:
            raise CheckpointError(
                f"the {self.arch_name} checkpoint has no class {name!r} (its classes: "
                f"{', '.join(self.class_names)})."
            ) from None


# torch's legacy (non-zip) serialisation starts with a pickled magic number.
_TORCH_LEGACY_MAGIC = (0x1950A86A20F9469CFC6C).to_bytes(10, "little")


def file_format(head: bytes, suffix: str = "") -> str:
    """ "torch-zip", "torch-legacy", "onnx" (by ``suffix``) or "unknown", from a file's first bytes."""
    if head.startswith(b"PK\x03\x04"):
        return "torch-zip"
    if head[:1] == b"\x80" and _TORCH_LEGACY_MAGIC in head[:16]:
        return "torch-legacy"
    if suffix.lower() == ".onnx":
        return "onnx"
    return "unknown"


@dataclass(frozen=True, slots=True)
class ModelInfo:
    """A network's metadata and the identity of the checkpoint file it was read from."""

    meta: ModelMeta
    path: Path
    sha256: str
    size_bytes: int
    #: How the file is serialised ("torch-zip", "torch-legacy"); ``meta.source_format`` names its layout.
    file_format: str

    def describe(self) -> dict[str, object]:
        """The checkpoint as run.json records it."""
        return {
            "path": str(self.path.resolve()),
            "size_bytes": self.size_bytes,
            "sha256": self.sha256,
            "format": self.file_format,
            "named_format": self.meta.source_format,
            "input_size": list(self.meta.preprocessing.input_size),  # = its output masks' size
        }
