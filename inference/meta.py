"""What a checkpoint says about its model, next to the weights: architecture, layout, classes, pre-processing.

With this, running a model never depends on remembering how it was trained (torchvision's ``Weights``
idea): ``build_model(meta)`` gives the right module and ``meta.preprocessing`` the right input.
"""

from __future__ import annotations

from dataclasses import dataclass

from torch import nn

from inference.enet import ENet
from inference.errors import CheckpointError
from inference.lanenet import LaneNet
from inference.preprocess import Preprocessing
from inference.variant import ENetVariant

ARCHS = {"enet": "ENet", "lanenet": "LaneNet"}

#: Cityscapes' 19 train ids, in order (road = 0).
CITYSCAPES_CLASSES = (
    "road", "sidewalk", "building", "wall", "fence", "pole", "traffic light", "traffic sign", "vegetation",
    "terrain", "sky", "person", "rider", "car", "truck", "bus", "train", "motorcycle", "bicycle",
)  # fmt: skip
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

    def class_index(self, name: str) -> int:
        """The argmax index of class ``name`` (e.g. ENet's "road"); ``CheckpointError`` when it has none."""
        try:
            return self.class_names.index(name)
        except ValueError:
            raise CheckpointError(
                f"the {self.arch_name} checkpoint has no class {name!r} (its classes: "
                f"{', '.join(self.class_names)})."
            ) from None


def build_model(meta: ModelMeta) -> nn.Module:
    """An untrained module of the architecture, layout and output sizes ``meta`` describes, in eval mode."""
    if meta.arch == "enet":
        return ENet(meta.num_classes, meta.variant).eval()
    if meta.arch == "lanenet":
        return LaneNet(meta.embedding_dim, meta.num_classes, meta.variant).eval()
    raise ValueError(f"unknown architecture {meta.arch!r}")
