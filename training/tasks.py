"""What differs between training ENet and LaneNet: the model and its metadata, and the loss of a batch.

A task from scratch uses the layout and pre-processing of the public checkpoint of its kind (so a
trained file runs exactly like those, and ``python -m inference info`` shows the same fields); a task
started from ``init_weights`` keeps that checkpoint's layout, classes and normalisation, with the
input size it is trained at (``TrainConfig.network_size``).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Protocol

import numpy as np
import torch
from torch import nn

from inference.checkpoints import load_model
from inference.errors import InferenceError
from inference.meta import CITYSCAPES_CLASSES, ENET, LANE_CLASSES, LANENET, ModelMeta
from inference.models import build_model
from inference.preprocess import ENET_CITYSCAPES_PREPROCESSING, LANENET_TUSIMPLE_PREPROCESSING
from inference.variant import CITYSCAPES_ENET, TUSIMPLE_LANENET
from training import losses
from training.config import TrainConfig
from training.errors import TrainError
from training.sources import Source

Losses = dict[str, torch.Tensor]


class Task(Protocol):
    meta: ModelMeta

    def build(self) -> nn.Module:
        """The module to train, initialised (from the seed, or from ``init_weights``)."""
        ...

    def loss(self, model: nn.Module, x: torch.Tensor, label: torch.Tensor) -> tuple[torch.Tensor, Losses]:
        """(total loss, named parts for the progress bar) of a normalised batch and its labels."""
        ...

    def state(self) -> dict[str, object]:
        """What the task computed up front and a resumed run must reuse (plain types and tensors)."""
        ...

    def restore(self, state: dict[str, object]) -> None: ...


def _initial(config: TrainConfig, default: ModelMeta) -> tuple[ModelMeta, dict[str, torch.Tensor] | None]:
    """The metadata to train under and the starting weights (``None`` = the seeded initialisation)."""
    if config.init_weights is None:
        return default, None
    try:
        loaded = load_model(config.init_weights, arch=config.task)
    except InferenceError as exc:
        raise TrainError(f"cannot start from {config.init_weights}: {exc}") from None
    meta = loaded.meta
    size = config.network_size  # the size trained at, whatever the starting checkpoint's was
    meta = replace(
        meta, preprocessing=replace(meta.preprocessing, input_size=size), source_format="roadconf/v1"
    )
    return meta, loaded.model.state_dict()


def _build(meta: ModelMeta, weights: dict[str, torch.Tensor] | None) -> nn.Module:
    model = build_model(meta)
    if weights is not None:
        model.load_state_dict(weights)
    return model.train()


def class_pixel_counts(source: Source, size: tuple[int, int], images: int, classes: int) -> np.ndarray:
    """Labelled pixels per class over ``images`` samples spread evenly over ``source`` (255 skipped).

    A source with a ``label_map(index, size)`` method is asked for the labels alone (no image read).
    """
    picks = np.unique(np.linspace(0, len(source) - 1, min(images, len(source))).round().astype(int))
    label_map = getattr(source, "label_map", None)
    counts = np.zeros(classes, np.int64)
    for index in picks.tolist():
        labels = label_map(index, size) if label_map is not None else source.load(index, size)[1]
        counts += np.bincount(labels[labels < classes].ravel(), minlength=classes)[:classes]
    return counts


class ENetTask:
    """ENet on train ids: cross-entropy (255 ignored), weighted as the ENet paper if configured."""

    def __init__(self, config: TrainConfig, source: Source) -> None:
        self.config = config
        self.source = source
        default = ModelMeta(
            ENET,
            CITYSCAPES_ENET,
            CITYSCAPES_CLASSES,
            replace(ENET_CITYSCAPES_PREPROCESSING, input_size=config.network_size),
        )
        self.meta, self._weights = _initial(config, default)
        if self.meta.num_classes != len(CITYSCAPES_CLASSES):
            raise TrainError(
                f"{config.init_weights} predicts {self.meta.num_classes} classes; ENet trains on the "
                f"{len(CITYSCAPES_CLASSES)} Cityscapes train ids."
            )
        self.weights: torch.Tensor | None = None
        self.pixel_counts: torch.Tensor | None = None

    def build(self) -> nn.Module:
        if self.config.class_weighting and self.weights is None:
            counts = class_pixel_counts(
                self.source, self.config.network_size, self.config.class_weight_images, self.meta.num_classes
            )
            self.pixel_counts = torch.from_numpy(counts)
            self.weights = torch.from_numpy(losses.enet_class_weights(counts, self.config.class_weight_c))
        return _build(self.meta, self._weights)

    def loss(self, model: nn.Module, x: torch.Tensor, label: torch.Tensor) -> tuple[torch.Tensor, Losses]:
        weights = None if self.weights is None else self.weights.to(x.device)
        return losses.segmentation_loss(model(x), label, weights), {}

    def state(self) -> dict[str, object]:
        return {"class_weights": self.weights, "pixel_counts": self.pixel_counts}

    def restore(self, state: dict[str, object]) -> None:
        self.weights = state.get("class_weights")  # type: ignore[assignment]
        self.pixel_counts = state.get("pixel_counts")  # type: ignore[assignment]


class LaneNetTask:
    """LaneNet: dice loss on the binary branch, discriminative loss on the embedding branch."""

    def __init__(self, config: TrainConfig, source: Source) -> None:
        self.config = config
        default = ModelMeta(
            LANENET,
            TUSIMPLE_LANENET,
            LANE_CLASSES,
            replace(LANENET_TUSIMPLE_PREPROCESSING, input_size=config.network_size),
            embedding_dim=4,
        )
        self.meta, self._weights = _initial(config, default)

    def build(self) -> nn.Module:
        return _build(self.meta, self._weights)

    def loss(self, model: nn.Module, x: torch.Tensor, label: torch.Tensor) -> tuple[torch.Tensor, Losses]:
        c = self.config
        binary, embedding = model(x)
        dice = losses.dice_loss(binary, label, c.dice_smooth)
        disc = losses.discriminative_loss(
            embedding, label, c.delta_v, c.delta_d, c.var_weight, c.dist_weight, c.reg_weight
        )
        total = c.binary_weight * dice + c.embedding_weight * disc.total
        return total, {"dice": dice, "var": disc.variance, "dist": disc.distance, "reg": disc.regularisation}

    def state(self) -> dict[str, object]:
        return {}

    def restore(self, state: dict[str, object]) -> None:
        return None


def make_task(config: TrainConfig, source: Source) -> Task:
    """The task of ``config.task`` over ``source``."""
    return ENetTask(config, source) if config.task == ENET else LaneNetTask(config, source)
