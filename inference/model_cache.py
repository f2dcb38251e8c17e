"""Networks built for the OpenVINO runtime once per checkpoint and kept on disk, so that a job starts in
a second and without torch.

A model is converted from the torch model (``openvino.convert_model``, which needs torch) with the
frame's pre-processing built in: uint8 BGR pixels (N, H, W, 3) in, colour order and normalisation
done by the runtime. It is kept in ``cache_dir()/models/<arch>-<key>/`` (``model.xml``/``.bin`` and
``info.json``, the checkpoint's ``ModelMeta``), where the key digests the checkpoint's sha256, the
OpenVINO version, the source of the code that defines and converts the graph, and the CPU's features;
OpenVINO's own compiled kernels are cached beside it (``compiled/``). A checkpoint is hashed on every
start (milliseconds); it is read and checked by ``load_model`` only when its key is not there yet.
An entry is written under a temporary name and renamed into place, so a killed build leaves nothing
half-made; an entry that does not read back is rebuilt.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path

import openvino as ov

from inference.errors import CheckpointError
from inference.meta import ModelInfo, ModelMeta, file_format
from ingest.cache import cache_dir

#: The modules whose source decides the converted graph: a change to any rebuilds the cache.
GRAPH_MODULES = (
    "blocks", "pooling", "stages", "enet", "lanenet", "variant", "formats", "checkpoints", "meta",
    "models", "preprocess", "torch_runtime", "model_cache",
)  # fmt: skip
_HERE = Path(__file__).resolve().parent


@dataclass(frozen=True, slots=True)
class CachedModel:
    """A built model: what it is, its OpenVINO model file, and where its compiled kernels go."""

    info: ModelInfo
    xml: Path
    compiled_dir: Path


def _code_digest() -> str:
    digest = hashlib.sha256()
    for name in GRAPH_MODULES:
        digest.update((_HERE / f"{name}.py").read_bytes())
    return digest.hexdigest()


def _cpu_features() -> str:
    """The CPU's model name and instruction-set flags (the kernels OpenVINO compiles depend on them)."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return ov.Core().get_property("CPU", "FULL_DEVICE_NAME")
    wanted = ("model name", "flags")
    return "\n".join(dict.fromkeys(line for line in lines if line.split(":")[0].strip() in wanted))


def _read_checkpoint_identity(path: Path) -> tuple[str, int, str]:
    """(sha256, size, serialisation format) of a checkpoint file."""
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist." if not path.exists() else
                              f"checkpoint {path} is not a file.")  # fmt: skip
    digest, size, head = hashlib.sha256(), 0, b""
    try:
        with open(path, "rb") as f:
            while chunk := f.read(1 << 20):
                head = head or chunk[:16]
                digest.update(chunk)
                size += len(chunk)
    except OSError as exc:
        raise CheckpointError(f"checkpoint {path} cannot be read: {exc.strerror or exc}.") from None
    return digest.hexdigest(), size, file_format(head, path.suffix)


def model_key(sha256: str, arch: str) -> str:
    """The cache entry's name for a checkpoint (see the module docstring)."""
    parts = [sha256, arch, ov.get_version(), _code_digest(), _cpu_features()]
    return f"{arch}-{hashlib.sha256(chr(0).join(parts).encode()).hexdigest()[:20]}"


def _build(path: Path, arch: str, dest: Path) -> None:
    """Convert the checkpoint (read and checked by ``load_model``) and write the entry ``dest``."""
    import torch  # only here: building needs the torch model
    from openvino.preprocess import ColorFormat, PrePostProcessor

    from inference.checkpoints import load_model
    from inference.torch_runtime import HEADS

    loaded = load_model(path, arch=arch)
    spec = loaded.meta.preprocessing
    width, height = spec.input_size
    head = HEADS[arch](loaded.model).eval()
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the tracer's notes on our shape checks: constant here
        model = ov.convert_model(head, example_input=torch.zeros(1, 3, height, width))
    ppp = PrePostProcessor(model)
    ppp.input().tensor().set_element_type(ov.Type.u8).set_layout(ov.Layout("NHWC")).set_color_format(
        ColorFormat.BGR
    )
    ppp.input().model().set_layout(ov.Layout("NCHW"))
    steps = ppp.input().preprocess().convert_element_type(ov.Type.f32)
    if spec.color_order == "rgb":
        steps.convert_color(ColorFormat.RGB)
    # (x * scale - mean) / std == (x - mean / scale) / (std / scale)
    steps.mean([m / spec.scale for m in spec.mean]).scale([s / spec.scale for s in spec.std])
    tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        ov.save_model(ppp.build(), tmp / "model.xml", compress_to_fp16=False)
        (tmp / "info.json").write_text(json.dumps({"meta": loaded.meta.to_dict(), "built_from": str(path)}))
        try:
            os.replace(tmp, dest)
        except OSError:  # another process built it meanwhile: keep theirs
            if not (dest / "info.json").is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def openvino_model(path: Path | str, arch: str) -> CachedModel:
    """The OpenVINO model of a checkpoint, built on first use (raises ``CheckpointError`` for a file
    that is not a checkpoint of ``arch``)."""
    path = Path(path)
    sha256, size, fmt = _read_checkpoint_identity(path)
    dest = cache_dir() / "models" / model_key(sha256, arch)
    for attempt in range(2):
        if not (dest / "info.json").is_file() or attempt:
            shutil.rmtree(dest, ignore_errors=True)
            dest.parent.mkdir(parents=True, exist_ok=True)
            _build(path, arch, dest)
        try:
            meta = ModelMeta.from_dict(json.loads((dest / "info.json").read_text())["meta"])
        except (OSError, ValueError, KeyError, TypeError):
            continue  # a damaged entry (a power cut after the rename): built again
        if meta.arch != arch:
            raise CheckpointError(f"checkpoint {path.name} holds {meta.arch_name} weights, not {arch}.")
        info = ModelInfo(meta, path, sha256, size, fmt)
        return CachedModel(info, dest / "model.xml", dest / "compiled")
    raise CheckpointError(f"the model cache in {dest.parent} cannot be written or read back.")
