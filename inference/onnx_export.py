"""ONNX export of ENet and LaneNet, and the onnxruntime check that an export matches PyTorch.

Public ENet ports fail here on ``MaxUnpool2d``; our modules unpool with plain element-wise ops
(``inference.pooling``), so the exported graph has no MaxUnpool and runs in onnxruntime as is. The
export uses torch's TorchScript-based exporter (``dynamo=False``): the newer one needs the
``onnxscript`` package, which the project does not otherwise depend on.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from inference.checkpoints import LoadedModel
from inference.errors import InferenceError
from inference.hardware import available_cores
from inference.meta import ENET
from inference.preprocess import Preprocessing, preprocess

OPSET = 17


def output_names(loaded: LoadedModel) -> list[str]:
    return ["logits"] if loaded.meta.arch == ENET else ["binary_logits", "embedding"]


def export_onnx(
    loaded: LoadedModel,
    path: str | os.PathLike[str],
    *,
    input_size: tuple[int, int] | None = None,
    opset: int = OPSET,
) -> Path:
    """Write ``loaded.model`` as ONNX for (batch, 3, height, width) inputs; the batch axis is dynamic.

    ``input_size`` (width, height) defaults to the checkpoint's; any multiple of 8 works.
    """
    width, height = input_size or loaded.meta.preprocessing.input_size
    if width % 8 or height % 8:
        raise InferenceError(f"ONNX input size {width}x{height} must be a multiple of 8 in both directions.")
    p = Path(path)
    names = output_names(loaded)
    dummy = torch.zeros(1, 3, height, width)
    axes = {name: {0: "batch"} for name in ["image", *names]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        torch.onnx.export(
            loaded.model.eval(),
            (dummy,),
            str(p),
            input_names=["image"],
            output_names=names,
            dynamic_axes=axes,
            opset_version=opset,
            dynamo=False,
        )
    return p


def onnx_session(path: str | os.PathLike[str], threads: int | None = None):  # -> onnxruntime.InferenceSession
    """An onnxruntime CPU session for an exported model, with ``threads`` intra-op threads (default: all)."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = threads or available_cores()
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


@dataclass(frozen=True, slots=True)
class OnnxCheck:
    """How closely onnxruntime reproduces PyTorch: per output the max and 99th-percentile |difference|,
    and the agreement of the argmax (ENet's class, LaneNet's lane bit).

    The max can be a few 1e-2 on ENet: where a 2x2 window holds a near-tie, float rounding can move
    the pooling switch, and the unpooled value lands one pixel away. The percentile stays ~1e-5.
    """

    max_abs_diff: dict[str, float]
    p99_abs_diff: dict[str, float]
    argmax_agreement: float  # fraction of pixels whose class (ENet) / lane bit (LaneNet) agree

    @property
    def ok(self) -> bool:
        return self.argmax_agreement >= 0.999


def check_onnx(
    loaded: LoadedModel,
    path: str | os.PathLike[str],
    images: Sequence[np.ndarray],
    *,
    input_size: tuple[int, int] | None = None,
    threads: int | None = None,
) -> OnnxCheck:
    """Run BGR ``images`` through PyTorch and the exported file at ``input_size``; compare the outputs."""
    spec = loaded.meta.preprocessing
    if input_size is not None:
        spec = Preprocessing(input_size, spec.color_order, spec.scale, spec.mean, spec.std)
    x = preprocess(images, spec)
    with torch.inference_mode():
        ours = loaded.model.eval()(x)
    ours = [ours] if isinstance(ours, torch.Tensor) else list(ours)
    theirs = onnx_session(path, threads).run(None, {"image": x.numpy()})
    diffs = {
        name: np.abs(a.numpy() - b) for name, a, b in zip(output_names(loaded), ours, theirs, strict=True)
    }
    agreement = float((ours[0].argmax(dim=1).numpy() == theirs[0].argmax(axis=1)).mean())
    return OnnxCheck(
        {k: float(d.max()) for k, d in diffs.items()},
        {k: float(np.percentile(d, 99)) for k, d in diffs.items()},
        agreement,
    )
