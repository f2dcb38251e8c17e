"""Named checkpoint formats of the public implementations, and their checked mapping onto our modules.

A format is recognised from its keys, knows the model it holds (architecture, layout, classes,
pre-processing: the facts in ``../shared/README.md``) and renames each of our tensors to its own.
``match_state_dict`` applies a renaming and checks it: every tensor of the file used, every one of
ours found, every shape equal; otherwise a ``CheckpointError`` names the first mismatch.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import torch
from torch import nn

from inference.blocks import DownsamplingBottleneck, InitialBlock, RegularBottleneck, UpsamplingBottleneck
from inference.errors import CheckpointError
from inference.meta import CITYSCAPES_CLASSES, ENET, LANE_CLASSES, LANENET, ModelMeta
from inference.preprocess import ENET_CITYSCAPES_PREPROCESSING, LANENET_TUSIMPLE_PREPROCESSING
from inference.stages import DILATION_PATTERN, Head
from inference.variant import CITYSCAPES_ENET, TUSIMPLE_LANENET

#: A renaming: our state-dict key -> (the file's key, whether the tensor is a transposed 1x1 conv).
Rename = Callable[[str], tuple[str, bool]]


@dataclass(frozen=True, slots=True)
class ExternalFormat:
    """A public implementation's bare state dict: how to recognise it, what it holds, how to rename."""

    name: str
    origin: str
    arch: str
    signature: tuple[str, ...]  # keys that are all present in this format and identify it
    meta: Callable[[Mapping[str, torch.Tensor]], ModelMeta]
    block_name: Callable[[str], str]  # our block path -> the file's block name
    inner: Mapping[str, Mapping[str, str]]  # block kind -> our sub-key prefix -> the file's
    transposed_1x1: frozenset[str] = frozenset()  # "kind:sub-prefix" of 1x1 convs stored as transposed convs

    def detect(self, state: Mapping[str, object]) -> bool:
        return all(key in state for key in self.signature)

    def rename_for(self, model: nn.Module) -> Rename:
        """The renaming of ``model``'s keys onto this format."""
        blocks = block_kinds(model)
        ordered = sorted(blocks, key=len, reverse=True)

        def rename(key: str) -> tuple[str, bool]:
            path = next((p for p in ordered if key.startswith(p + ".")), None)
            if path is None:
                raise CheckpointError(f"the {self.name} format has no tensor for our {key!r}.")
            kind, rest = blocks[path], key[len(path) + 1 :]
            for ours, theirs in self.inner[kind].items():
                if rest.startswith(ours):
                    source = f"{self.block_name(path)}.{theirs}{rest[len(ours) :]}"
                    return source, f"{kind}:{ours}" in self.transposed_1x1
            raise CheckpointError(f"the {self.name} format has no tensor for our {key!r}.")

        return rename


def block_kinds(model: nn.Module) -> dict[str, str]:
    """Module path -> "initial" / "down" / "up" / "regular" / "head" for every block of an ENet-like model."""
    kinds = {
        InitialBlock: "initial",
        DownsamplingBottleneck: "down",
        UpsamplingBottleneck: "up",
        RegularBottleneck: "regular",
        Head: "head",
    }
    return {path: kinds[type(m)] for path, m in model.named_modules() if type(m) in kinds}


def _class_count(state: Mapping[str, torch.Tensor], key: str, dim: int) -> int:
    value = state.get(key)
    if not isinstance(value, torch.Tensor) or value.ndim != 4:
        raise CheckpointError(f"the checkpoint's {key!r} is not a 4-d conv weight.")
    return int(value.shape[dim])


# --- torch_semantic_segmentation/enet: bernardomig/torch_semantic_segmentation (Cityscapes) ---------------


def _bernardomig_meta(state: Mapping[str, torch.Tensor]) -> ModelMeta:
    classes = _class_count(state, "fullconv.weight", 0)
    if classes != len(CITYSCAPES_CLASSES):
        raise CheckpointError(
            f"this ENet checkpoint has {classes} output classes, but the Cityscapes ENet format has "
            f"{len(CITYSCAPES_CLASSES)} (road = 0)."
        )
    return ModelMeta(
        ENET,
        CITYSCAPES_ENET,
        CITYSCAPES_CLASSES,
        ENET_CITYSCAPES_PREPROCESSING,
        0,
        "torch_semantic_segmentation/enet",
    )


def _bernardomig_block(path: str) -> str:
    if path == "stem.initial":
        return "init_block"
    if path == "branch.head":
        return "fullconv"
    m = re.fullmatch(r"(?:stem|branch)\.stage(\d)\.(?:(down|up)|blocks\.(\d+)|(\d+))", path)
    if m is None:
        raise CheckpointError(f"the torch_semantic_segmentation/enet format has no block for our {path!r}.")
    stage, resize, in_stage, stage3 = m.groups()
    index = 0 if resize else int(in_stage or stage3) + 1
    return f"bottleneck{stage}_{index}"


_BERNARDOMIG_BOTTLENECK = {
    "reduce.conv.": "conv1.0.",
    "reduce.bn.": "conv1.1.",
    "reduce.act.": "conv1.2.",
    "middle.first.conv.": "conv2.0.",
    "middle.first.bn.": "conv2.1.",
    "middle.second.conv.": "conv2.2.",
    "middle.second.bn.": "conv2.3.",
    "middle.second.act.": "conv2.4.",
    "middle.conv.": "conv2.0.",
    "middle.bn.": "conv2.1.",
    "middle.act.": "conv2.2.",
    "expand.conv.": "conv3.0.",
    "expand.bn.": "conv3.1.",
    "shortcut.conv.": "pad.0.",
    "shortcut.bn.": "pad.1.",
    "out_act.": "activation.",
}

ENET_CITYSCAPES = ExternalFormat(
    name="torch_semantic_segmentation/enet",
    origin="bernardomig/torch_semantic_segmentation (ENet, Cityscapes)",
    arch=ENET,
    signature=("init_block.conv.weight", "bottleneck1_0.conv1.0.weight", "fullconv.weight"),
    meta=_bernardomig_meta,
    block_name=_bernardomig_block,
    inner={
        "initial": {"conv.": "conv.", "bn.": "bn.", "act.": "activation."},
        "down": _BERNARDOMIG_BOTTLENECK,
        "up": _BERNARDOMIG_BOTTLENECK,
        "regular": _BERNARDOMIG_BOTTLENECK,
        "head": {"conv.": ""},
    },
    # Its upsampling bottleneck's 1x1 convs are ConvTranspose2d: same maths, weight dims 0 and 1 swapped.
    transposed_1x1=frozenset({"up:reduce.conv.", "up:expand.conv."}),
)


# --- lanenet_pytorch/lanenet: ms5898/LaneNet-PyTorch (TuSimple) -------------------------------------------


def _lanenet_meta(state: Mapping[str, torch.Tensor]) -> ModelMeta:
    classes = _class_count(state, "binary_transposed_conv.weight", 1)
    if classes != len(LANE_CLASSES):
        raise CheckpointError(
            f"this LaneNet checkpoint's binary branch has {classes} classes, "
            "but LaneNet's has 2 (background, lane)."
        )
    embedding_dim = _class_count(state, "embedding_transposed_conv.weight", 1)
    return ModelMeta(
        LANENET,
        TUSIMPLE_LANENET,
        LANE_CLASSES,
        LANENET_TUSIMPLE_PREPROCESSING,
        embedding_dim,
        "lanenet_pytorch/lanenet",
    )


def _middle_kind(index: int) -> str:
    dilation = DILATION_PATTERN[index]
    return "asymmetric" if dilation == 0 else "regular" if dilation == 1 else "dilated"


def _lanenet_block(path: str) -> str:
    if path == "stem.initial":
        return "initial_block"
    if m := re.fullmatch(r"stem\.stage([12])\.down", path):
        return f"downsample{m[1]}_0"
    if m := re.fullmatch(r"stem\.stage1\.blocks\.(\d+)", path):
        return f"regular1_{int(m[1]) + 1}"
    if m := re.fullmatch(r"stem\.stage2\.blocks\.(\d+)", path):
        i = int(m[1])
        return f"{_middle_kind(i)}2_{i + 1}"
    if m := re.fullmatch(r"(binary|embedding)\.stage3\.(\d+)", path):
        branch, i = m[1], int(m[2])
        if branch == "embedding" and i == 6:
            return "asymmetric_bembedding_3_6"  # misspelt so in the file
        return f"{_middle_kind(i)}_{branch}_3_{i}"
    if m := re.fullmatch(r"(binary|embedding)\.stage([45])\.up", path):
        return f"upsample_{m[1]}_{m[2]}_0"
    if m := re.fullmatch(r"(binary|embedding)\.stage([45])\.blocks\.(\d+)", path):
        return f"regular_{m[1]}_{m[2]}_{int(m[3]) + 1}"
    if m := re.fullmatch(r"(binary|embedding)\.head", path):
        return f"{m[1]}_transposed_conv"
    raise CheckpointError(f"the lanenet_pytorch/lanenet format has no block for our {path!r}.")


_LANENET_BOTTLENECK = {
    "reduce.conv.": "ext_conv1.0.",
    "reduce.bn.": "ext_conv1.1.",
    "reduce.act.": "ext_conv1.2.",
    "middle.first.conv.": "ext_conv2.0.",
    "middle.first.bn.": "ext_conv2.1.",
    "middle.first.act.": "ext_conv2.2.",
    "middle.second.conv.": "ext_conv2.3.",
    "middle.second.bn.": "ext_conv2.4.",
    "middle.second.act.": "ext_conv2.5.",
    "middle.conv.": "ext_conv2.0.",
    "middle.bn.": "ext_conv2.1.",
    "middle.act.": "ext_conv2.2.",
    "expand.conv.": "ext_conv3.0.",
    "expand.bn.": "ext_conv3.1.",
    "expand.act.": "ext_conv3.2.",
    "out_act.": "out_activation.",
}

LANENET_TUSIMPLE = ExternalFormat(
    name="lanenet_pytorch/lanenet",
    origin="ms5898/LaneNet-PyTorch (LaneNet, TuSimple)",
    arch=LANENET,
    signature=(
        "initial_block.main_branch.weight",
        "binary_transposed_conv.weight",
        "embedding_transposed_conv.weight",
    ),
    meta=_lanenet_meta,
    block_name=_lanenet_block,
    inner={
        "initial": {"conv.": "main_branch.", "bn.": "batch_norm.", "act.": "out_activation."},
        "down": _LANENET_BOTTLENECK,
        "regular": _LANENET_BOTTLENECK,
        "up": {
            "shortcut.conv.": "main_conv1.0.",
            "shortcut.bn.": "main_conv1.1.",
            "reduce.conv.": "ext_conv1.0.",
            "reduce.bn.": "ext_conv1.1.",
            "middle.conv.": "ext_tconv1.",
            "middle.bn.": "ext_tconv1_bnorm.",
            "expand.conv.": "ext_conv2.0.",
            "expand.bn.": "ext_conv2.1.",
            "out_act.": "out_activation.",
        },
        "head": {"conv.": ""},
    },
)

EXTERNAL_FORMATS = (ENET_CITYSCAPES, LANENET_TUSIMPLE)


def identity_rename(key: str) -> tuple[str, bool]:
    """The renaming for our own format: keys are ours already."""
    return key, False


def _check_values(value: torch.Tensor, key: str, label: str) -> None:
    """Refuse a tensor with NaN or infinite values, or a batch norm's negative running variance: loaded,
    they give every frame the same meaningless output without any error."""
    if value.is_floating_point() and not bool(torch.isfinite(value).all()):
        bad = int((~torch.isfinite(value)).sum())
        raise CheckpointError(
            f"{label}'s tensor {key!r} holds {bad} NaN or infinite value(s); refused: the weights are "
            "damaged."
        )
    if key.endswith("running_var") and bool((value < 0).any()):
        raise CheckpointError(
            f"{label}'s tensor {key!r} holds a negative variance; refused: the weights are damaged."
        )


def match_state_dict(
    source: Mapping[str, object], model: nn.Module, rename: Rename, label: str
) -> dict[str, torch.Tensor]:
    """Our state dict for ``model`` from a file's ``source`` tensors, checked in full.

    Every key of ``model`` must find a tensor of the same shape (after un-transposing a transposed 1x1
    conv) and every tensor of ``source`` must be used; the first violation is a ``CheckpointError``
    that names the tensor. ``label`` names the file in messages.
    """
    mapped: dict[str, torch.Tensor] = {}
    used: set[str] = set()
    for key, ref in model.state_dict().items():
        source_key, transposed = rename(key)
        if source_key not in source:
            raise CheckpointError(f"{label} lacks the tensor {source_key!r} that {key!r} needs.")
        value = source[source_key]
        if not isinstance(value, torch.Tensor):
            raise CheckpointError(
                f"{label}'s entry {source_key!r} is a {type(value).__name__}, not a tensor."
            )
        expected = ref.transpose(0, 1).shape if transposed else ref.shape
        if value.shape != expected:
            raise CheckpointError(
                f"{label}'s tensor {source_key!r} has shape {list(value.shape)}, "
                f"but the model needs {list(expected)} there."
            )
        if value.is_floating_point() != ref.is_floating_point():
            raise CheckpointError(
                f"{label}'s tensor {source_key!r} has dtype {value.dtype}, expected {ref.dtype}."
            )
        _check_values(value, source_key, label)
        mapped[key] = (value.transpose(0, 1) if transposed else value).to(ref.dtype).contiguous()
        used.add(source_key)
    unused = [key for key in source if key not in used]
    if unused:
        raise CheckpointError(
            f"{label} has {len(unused)} tensor(s) the model does not use, the first being {unused[0]!r}."
        )
    return mapped
