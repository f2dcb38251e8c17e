"""ENet and LaneNet: models, checkpoints, pre-processing, one predictor per network, the batched runner
and lane clustering.

``NetworkRunner`` runs both networks on a job's frames; a ``Predictor`` runs one of them (the
evaluation and the benchmarks); ``load_model`` reads a checkpoint (untrusted: ``weights_only``).
"""

from inference.checkpoints import LoadedModel, convert_checkpoint, load_model, save_checkpoint
from inference.config import InferenceConfig
from inference.enet import ENet, enet
from inference.errors import CheckpointError, ConfigError, ImageError, InferenceError
from inference.hardware import Placement
from inference.lanenet import LaneNet, lanenet
from inference.lanes import LaneClustering, LaneClusters
from inference.meta import ModelMeta
from inference.onnx_export import check_onnx, export_onnx
from inference.predictor import Predictor
from inference.runner import FrameOutputs, NetworkOutputs, NetworkRunner, Timings

__all__ = [
    "CheckpointError",
    "ConfigError",
    "ENet",
    "FrameOutputs",
    "ImageError",
    "InferenceConfig",
    "InferenceError",
    "LaneClustering",
    "LaneClusters",
    "LaneNet",
    "LoadedModel",
    "ModelMeta",
    "NetworkOutputs",
    "NetworkRunner",
    "Placement",
    "Predictor",
    "Timings",
    "check_onnx",
    "convert_checkpoint",
    "enet",
    "export_onnx",
    "lanenet",
    "load_model",
    "save_checkpoint",
]
