"""Loading and saving checkpoints: untrusted files read safely, formats auto-detected, mapping checked.

``load_model(path)`` reads any supported file once, with ``torch.load(weights_only=True)`` (a file
that needs arbitrary unpickling is refused), recognises its format from its keys (a public
implementation's bare state dict, see ``inference.formats``, or our own ``roadconf/v1``), builds the
matching module and loads the checked weights; the ``LoadedModel`` says where it came from (path,
size, sha256 of those very bytes, serialisation and named format), which is what run.json records.
``save_checkpoint`` writes ``roadconf/v1``: the weights plus architecture, layout, class names and
pre-processing, in plain types only.
"""

from __future__ import annotations

import io
import os
import pickle
import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from inference.checkpoint_paths import missing_checkpoint
from inference.digest import sha256_of
from inference.errors import CheckpointError
from inference.formats import EXTERNAL_FORMATS, ExternalFormat, identity_rename, match_state_dict
from inference.meta import ARCHS, LANENET, ModelInfo, ModelMeta, file_format
from inference.models import build_model
from inference.preprocess import Preprocessing
from inference.variant import ENetVariant

OWN_FORMAT = "roadconf/v1"


@dataclass(frozen=True, slots=True)
class LoadedModel:
    """A model in eval mode on the CPU with what it is (``info.meta.preprocessing`` says how to feed it,
    the rest where its weights came from)."""

    model: nn.Module
    info: ModelInfo
    subnormals_zeroed: int = 0

    @property
    def meta(self) -> ModelMeta:
        return self.info.meta

    @property
    def path(self) -> Path:
        return self.info.path

    def describe(self) -> dict[str, object]:
        return self.info.describe()


def _read_bytes(p: Path) -> bytes:
    if not p.exists():
        raise CheckpointError(missing_checkpoint(p))
    if not p.is_file():
        raise CheckpointError(f"checkpoint {p} is not a file.")
    try:
        return p.read_bytes()
    except OSError as exc:
        raise CheckpointError(f"checkpoint {p} cannot be read: {exc.strerror or exc}.") from None


#: How a file torch.load reads begins: a zip archive (torch's own format) or a pickle (the legacy one).
_TORCH_MAGIC = (b"PK\x03\x04", b"\x80")


def read_checkpoint(path: str | os.PathLike[str], data: bytes | None = None) -> object:
    """``torch.load(path, weights_only=True)`` (of ``data``, the file's bytes, when given), with every
    failure turned into one clear sentence."""
    p = Path(path)
    data = _read_bytes(p) if data is None else data
    if data and not data.startswith(_TORCH_MAGIC):  # (an empty file: truncated, said below)
        raise CheckpointError(
            f"checkpoint {p} is not a PyTorch file (one is a zip archive or a pickle; this one begins "
            f"{data[:12]!r})."
        )
    try:
        with warnings.catch_warnings():
            # torch's note on newer pickle protocols; the file is refused or read, either way said here
            warnings.filterwarnings("ignore", message="Detected pickle protocol")
            return torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(_unpickling_refusal(p, str(exc))) from None
    except Exception as exc:  # torch.load reports damage as RuntimeError, EOFError, ValueError, OSError...
        raise CheckpointError(
            f"checkpoint {p} is not a readable PyTorch file (corrupt or truncated: {_first_sentence(exc)})."
        ) from None


def _first_sentence(exc: BaseException) -> str:
    text = str(exc).strip()
    if not text:
        return type(exc).__name__
    return text.splitlines()[0].split(". ")[0].rstrip(".")[:120]


def _unpickling_refusal(path: Path, text: str) -> str:
    """One sentence for a file that ``torch.load(weights_only=True)`` would not unpickle."""
    if "Weights only load failed" not in text:
        return f"checkpoint {path} is not a readable PyTorch file (corrupt or truncated)."
    found = re.search(r"GLOBAL ([\w.]+)", text)
    if found:
        return (
            f"checkpoint {path} needs arbitrary code to unpickle (it refers to {found[1]}); "
            "refused: checkpoints are untrusted."
        )
    detail = re.search(r"WeightsUnpickler error:\s*(.+)", text)
    reason = f" ({detail[1].strip().rstrip('.')})" if detail else ""
    return (
        f"checkpoint {path} is not a plain-weights PyTorch file that the safe loader reads{reason}; "
        "refused: checkpoints are untrusted."
    )


def _unwrap(raw: object, label: str) -> Mapping[str, object]:
    """The state dict in a file: bare or under "state_dict"/"model"; DataParallel's "module." dropped."""
    if not isinstance(raw, Mapping):
        raise CheckpointError(f"{label} holds a {type(raw).__name__}, not a state dict.")
    for wrapper in ("state_dict", "model"):
        inner = raw.get(wrapper)
        if "format" not in raw and isinstance(inner, Mapping):
            raw = inner
            break
    keys = [k for k in raw if isinstance(k, str)]
    if len(keys) != len(raw):
        raise CheckpointError(f"{label} has non-text keys, so it is not a state dict.")
    if keys and all(k.startswith("module.") for k in keys):
        raw = {k[len("module.") :]: v for k, v in raw.items()}
    return raw


def _own_meta(raw: Mapping[str, object], label: str) -> ModelMeta:
    """Validate the fields of a ``roadconf/v1`` file and return its metadata."""
    if raw.get("format") != OWN_FORMAT:
        raise CheckpointError(
            f"{label} is of format {raw.get('format')!r}; this version reads {OWN_FORMAT!r}."
        )
    missing = [
        k
        for k in (
            "arch",
            "variant",
            "class_names",
            "input_size",
            "color_order",
            "normalisation",
            "state_dict",
        )
        if k not in raw
    ]
    if missing:
        raise CheckpointError(f"{label} lacks the field {missing[0]!r} of the {OWN_FORMAT} format.")
    arch = raw["arch"]
    if arch not in ARCHS:
        raise CheckpointError(f"{label} names an unknown architecture {arch!r} (known: {', '.join(ARCHS)}).")
    names = raw["class_names"]
    if not isinstance(names, list | tuple) or not names or not all(isinstance(n, str) for n in names):
        raise CheckpointError(f"{label}'s class_names must be a non-empty list of names.")
    embedding_dim = raw.get("embedding_dim", 0)
    if arch == LANENET:
        if len(names) != 2:
            raise CheckpointError(f"{label} is a LaneNet with {len(names)} binary classes; LaneNet's has 2.")
        if not isinstance(embedding_dim, int) or embedding_dim < 1:
            raise CheckpointError(f"{label} is a LaneNet without a positive embedding_dim.")
    try:
        variant = ENetVariant.from_dict(raw["variant"])
    except CheckpointError as exc:
        raise CheckpointError(f"{label}: {exc}") from None
    try:
        preprocessing = Preprocessing.from_dict(dict(raw))
    except CheckpointError as exc:
        raise CheckpointError(f"{label}: {exc}") from None
    return ModelMeta(str(arch), variant, tuple(names), preprocessing, int(embedding_dim), OWN_FORMAT)


def _identify(raw: object, label: str) -> tuple[ModelMeta, Mapping[str, object], ExternalFormat | None]:
    """(metadata, tensors, external format or None for ours) of a loaded file."""
    if isinstance(raw, Mapping) and "format" in raw:
        meta = _own_meta(raw, label)
        state = raw["state_dict"]
        if not isinstance(state, Mapping):
            raise CheckpointError(f"{label}'s state_dict is not a dict.")
        return meta, state, None
    state = _unwrap(raw, label)
    for fmt in EXTERNAL_FORMATS:
        if fmt.detect(state):
            try:
                meta = fmt.meta(state)
            except CheckpointError as exc:
                raise CheckpointError(f"{label}: {exc}") from None
            return meta, state, fmt
    known = ", ".join(f"{f.name} ({f.origin})" for f in EXTERNAL_FORMATS)
    raise CheckpointError(f"{label} is not a checkpoint of a known format: {known}, or {OWN_FORMAT}.")


def load_model(path: str | os.PathLike[str], *, arch: str | None = None) -> LoadedModel:
    """Read, recognise, build and load a checkpoint; ``arch`` ("enet"/"lanenet") refuses any other model."""
    p = Path(path)
    label = f"checkpoint {p.name}"
    data = _read_bytes(p)
    meta, state, fmt = _identify(read_checkpoint(p, data), label)
    if arch is not None and meta.arch != arch:
        raise CheckpointError(
            f"{label} holds {meta.arch_name} weights, but {ARCHS.get(arch, arch)} weights were expected here."
        )
    model = build_model(meta)
    rename = identity_rename if fmt is None else fmt.rename_for(model)
    label = f"{label} ({meta.source_format})"
    model.load_state_dict(match_state_dict(state, model, rename, label))
    info = ModelInfo(meta, p, sha256_of(p, data), len(data), file_format(data[:16], p.suffix))
    return LoadedModel(model.eval(), info, zero_subnormals(model))


def zero_subnormals(model: nn.Module) -> int:
    """Set weights below float32's normal range (|w| < 1.2e-38) to 0; return how many there were.

    They change no output measurably, but x86 CPUs compute with subnormal numbers many times slower:
    the shared LaneNet checkpoint has 17,328 of them, which make its forward pass ~3x slower on CPU.
    """
    count = 0
    with torch.no_grad():
        for tensor in model.state_dict().values():
            if tensor.is_floating_point():
                tiny = (tensor != 0) & (tensor.abs() < torch.finfo(tensor.dtype).tiny)
                count += int(tiny.sum())
                tensor[tiny] = 0
    return count


def save_checkpoint(path: str | os.PathLike[str], model: nn.Module, meta: ModelMeta) -> Path:
    """Write ``model`` and ``meta`` as ``roadconf/v1`` (plain types + tensors, ``weights_only``-safe)."""
    p = Path(path)
    payload: dict[str, object] = {
        "format": OWN_FORMAT,
        "arch": meta.arch,
        "variant": meta.variant.to_dict(),
        "class_names": list(meta.class_names),
        "embedding_dim": meta.embedding_dim,
        **meta.preprocessing.to_dict(),
        "converted_from": meta.source_format,
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
    }
    tmp = p.with_name(p.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(p)
    return p


def convert_checkpoint(source: str | os.PathLike[str], target: str | os.PathLike[str]) -> Path:
    """Read any supported checkpoint and write it as ``roadconf/v1``."""
    loaded = load_model(source)
    return save_checkpoint(target, loaded.model, loaded.meta)
