"""ENet and LaneNet: models, checkpoints, pre-processing, batched runner and lane clustering.

The main names are importable from here (``from inference import NetworkRunner``); they are loaded on
first use, so importing ``inference.config`` alone stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "NetworkRunner": "inference.runner",
    "NetworkOutputs": "inference.runner",
    "FrameOutputs": "inference.runner",
    "Timings": "inference.runner",
    "InferenceConfig": "inference.config",
    "LoadedModel": "inference.checkpoints",
    "load_model": "inference.checkpoints",
    "save_checkpoint": "inference.checkpoints",
    "convert_checkpoint": "inference.checkpoints",
    "ModelMeta": "inference.meta",
    "ENet": "inference.enet",
    "LaneNet": "inference.lanenet",
    "enet": "inference.enet",
    "lanenet": "inference.lanenet",
    "export_onnx": "inference.onnx_export",
    "check_onnx": "inference.onnx_export",
    "InferenceError": "inference.errors",
    "CheckpointError": "inference.errors",
    "ImageError": "inference.errors",
    "ConfigError": "inference.errors",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'inference' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
