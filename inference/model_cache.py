"""Networks built for the OpenVINO runtime once per checkpoint and kept on disk, so that a job has its
networks within a second of its start, and without torch.

A model is converted from the torch model (``openvino.convert_model``, which needs torch) with the
frame's normalisation built in: one frame of uint8 pixels (1, H, W, 3) in, in the checkpoint's colour
order (the runtime swaps a BGR frame's channels with OpenCV in a tenth of a millisecond, where the
model's own swap took 3 ms of ENet's frame). It is kept in ``cache_dir()/models/<arch>-<key>/``
(``model.xml``/``.bin`` and ``info.json``, the checkpoint's ``ModelMeta``), where the key digests the
checkpoint's sha256, the OpenVINO version, the source of the code that defines and converts the
graph, and the CPU's features; OpenVINO's own compiled kernels are cached beside it (``compiled/``).
A checkpoint is hashed on every start (milliseconds); it is read and checked by ``load_model`` only
when its key is not there yet.

The cache is not trusted: an entry proves it is the one its key names before it is used. Its
``info.json`` records the key, the checkpoint's sha256 and the sha256 of each of its files when it was
built; an entry whose record does not match, or whose files do not match their digests (a truncated
or edited ``model.bin``, a missing ``model.xml``, another model's graph), is built again, saying so.
The compiled kernels are held to the digests recorded when OpenVINO wrote them (``compiled_kernels``).
An entry is written under a temporary name and renamed into place, so a killed build leaves nothing
half-made. A cache that cannot be written (no permission, a path under a file) is not a failure: the
models are built for this run only, in a private folder, and the job says so.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import json
import os
import shutil
import tempfile
import warnings
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from common.cache import cache_dir
from inference.checkpoint_paths import missing_checkpoint
from inference.digest import file_sha256, sha256_of
from inference.errors import CheckpointError
from inference.meta import ModelInfo, ModelMeta, file_format
from inference.openvino_import import convert_model, ov

#: The modules whose source decides the converted graph: a change to any rebuilds the cache.
GRAPH_MODULES = (
    "blocks",
    "pooling",
    "stages",
    "enet",
    "lanenet",
    "variant",
    "formats",
    "checkpoints",
    "meta",
    "models",
    "preprocess",
    "torch_runtime",
    "model_cache",
)
#: What an entry's ``info.json`` says it is; another format is an entry to rebuild.
ENTRY_FORMAT = "roadconf.model-cache/2"
#: The files of an entry whose digests its ``info.json`` records.
ENTRY_FILES = ("model.xml", "model.bin")
#: Beside the compiled kernels: each kernel file's sha256, as OpenVINO wrote it.
KERNEL_DIGESTS = "digests.json"
_HERE = Path(__file__).resolve().parent


@dataclass(frozen=True, slots=True)
class CachedModel:
    """A built model: what it is, its OpenVINO model file, where its compiled kernels go (``None``:
    nowhere, they cannot be kept), and what the user should be told about the cache."""

    info: ModelInfo
    xml: Path
    compiled_dir: Path | None
    warnings: tuple[str, ...] = ()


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
        raise CheckpointError(
            missing_checkpoint(path) if not path.exists() else f"checkpoint {path} is not a file."
        )
    try:
        with open(path, "rb") as f:
            head = f.read(16)
        return sha256_of(path), path.stat().st_size, file_format(head, path.suffix)
    except OSError as exc:
        raise CheckpointError(f"checkpoint {path} cannot be read: {exc.strerror or exc}.") from None


def model_key(sha256: str, arch: str) -> str:
    """The cache entry's name for a checkpoint (see the module docstring)."""
    parts = [sha256, arch, ov.get_version(), _code_digest(), _cpu_features()]
    return f"{arch}-{hashlib.sha256(chr(0).join(parts).encode()).hexdigest()[:20]}"


def _build(path: Path, arch: str, dest: Path, announce: Announce | None = None) -> None:
    """Convert the checkpoint (read and checked by ``load_model``) and write the entry ``dest``;
    ``announce()`` is entered around the conversion, once the checkpoint proved to be one."""
    from inference.checkpoints import load_model

    loaded = load_model(path, arch=arch)
    with announce() if announce is not None else contextlib.nullcontext():
        _convert(loaded, arch, dest, path)


def _convert(loaded: Any, arch: str, dest: Path, path: Path) -> None:
    """The checkpoint's model converted and its entry written (``_build``)."""
    import torch  # only here: building needs the torch model
    from openvino.preprocess import ColorFormat, PrePostProcessor

    from inference.torch_runtime import HEADS

    spec = loaded.meta.preprocessing
    width, height = spec.input_size
    head = HEADS[arch](loaded.model).eval()
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the tracer's notes on our shape checks: constant here
        model = convert_model(head, example_input=torch.zeros(1, 3, height, width))
    ppp = PrePostProcessor(model)
    ppp.input().tensor().set_element_type(ov.Type.u8).set_layout(ov.Layout("NHWC")).set_color_format(
        ColorFormat.RGB if spec.color_order == "rgb" else ColorFormat.BGR
    )
    ppp.input().model().set_layout(ov.Layout("NCHW"))
    steps = ppp.input().preprocess().convert_element_type(ov.Type.f32)
    # (x * scale - mean) / std == (x - mean / scale) / (std / scale)
    steps.mean([m / spec.scale for m in spec.mean]).scale([s / spec.scale for s in spec.std])
    built = ppp.build()
    # One frame of the checkpoint's input size per request, as the runtime submits them: with static
    # shapes OpenVINO plans every kernel when it compiles (a first inference as fast as the next) and
    # picks faster ones (ENet 25 % faster than with dynamic shapes on an AVX2 CPU, the same outputs).
    built.reshape([1, height, width, 3])
    tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        ov.save_model(built, tmp / "model.xml", compress_to_fp16=False)
        record = {
            "format": ENTRY_FORMAT,
            "key": dest.name,
            "checkpoint_sha256": loaded.info.sha256,
            "meta": loaded.meta.to_dict(),
            "built_from": str(path),
            "files": {name: file_sha256(tmp / name) for name in ENTRY_FILES},
        }
        (tmp / "info.json").write_text(json.dumps(record))
        try:
            os.replace(tmp, dest)
        except OSError:  # another process built it meanwhile: keep theirs (it is checked on use)
            if not (dest / "info.json").is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def entry_problem(dest: Path, sha256: str) -> str | None:
    """Why the entry ``dest`` is not the model of the checkpoint ``sha256`` it is named for; ``None``
    when it is (see the module docstring)."""
    if dest.is_symlink():
        return "it is a symbolic link, not the folder it was built as"
    if dest.exists() and not dest.is_dir():
        return "it is a file, not the folder it was built as"
    try:
        record = json.loads((dest / "info.json").read_text(encoding="utf-8"))
    except FileNotFoundError:
        return "it is not there"
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        return f"its info.json cannot be read ({type(exc).__name__})"
    if not isinstance(record, dict) or record.get("format") != ENTRY_FORMAT:
        return "it was written by another version of this program"
    if record.get("key") != dest.name or record.get("checkpoint_sha256") != sha256:
        return "it holds another checkpoint's model"
    files = record.get("files")
    if not isinstance(files, dict):
        return "its info.json lists no files"
    for name in ENTRY_FILES:
        try:
            digest = file_sha256(dest / name)
        except OSError:
            return f"its {name} is missing"
        if digest != files.get(name):
            return f"its {name} is not the file it was built with"
    return None


def _meta(dest: Path) -> ModelMeta:
    return ModelMeta.from_dict(json.loads((dest / "info.json").read_text(encoding="utf-8"))["meta"])


_private: list[Path] = []


@atexit.register
def _remove_private() -> None:
    for folder in _private:
        shutil.rmtree(folder, ignore_errors=True)


def _models_dir() -> tuple[Path, str | None]:
    """Where entries are kept, and a warning when that is not the cache (it cannot be written: the
    models go to a folder of this process's, removed at its exit)."""
    folder = cache_dir() / "models"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return folder, None
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
    if not _private:
        _private.append(Path(tempfile.mkdtemp(prefix="roadconf-models-")))
    return _private[0], (
        f"the model cache {folder} cannot be written ({why}), so the networks' models were built for "
        "this run only (about 15 s each); set $ROADCONF_CACHE to a writable folder to keep them"
    )


def _readable_entry(folder: Path, key: str, sha256: str) -> Path | None:
    """An existing sound entry in the cache that cannot be written (one built before it became so)."""
    dest = cache_dir() / "models" / key
    if folder != dest.parent and entry_problem(dest, sha256) is None:
        return dest
    return None


#: What a caller enters while a model is built (``job.build_notice``): a context manager's factory.
Announce = Callable[[], AbstractContextManager[Any]]

#: What rebuilding an entry in this process said, by entry, for each later use in the process to say
#: too (a job describes its networks, then loads them on another thread: both tell the job).
_rebuilt: dict[Path, tuple[str, ...]] = {}


def openvino_model(path: Path | str, arch: str, announce: Announce | None = None) -> CachedModel:
    """The OpenVINO model of a checkpoint, built on first use and again whenever its entry does not
    prove sound (raises ``CheckpointError`` for a file that is not a checkpoint of ``arch``);
    ``announce()``, a context manager, is entered while it is built (the caller says so)."""
    cached = _cached_model(Path(path), arch, build=True, announce=announce)
    assert cached is not None
    return cached


def openvino_model_if_cached(path: Path | str, arch: str) -> CachedModel | None:
    """``openvino_model`` where its entry is already sound in the cache, else ``None`` (nothing built:
    what a job may do before it has checked its inputs)."""
    return _cached_model(Path(path), arch, build=False)


def _cached_model(path: Path, arch: str, build: bool, announce: Announce | None = None) -> CachedModel | None:
    sha256, size, fmt = _read_checkpoint_identity(path)
    key = model_key(sha256, arch)
    folder, cache_warning = _models_dir()
    notes = [cache_warning] if cache_warning else []
    dest = _readable_entry(folder, key, sha256) if cache_warning else None
    if dest is None:
        dest = folder / key
        problem = entry_problem(dest, sha256)
        if problem is None:
            notes.extend(_rebuilt.get(dest, ()))
        elif not build:
            return None
        else:
            if problem != "it is not there":
                notes.append(f"the cached model of {path.name} was built again: {problem}")
                _rebuilt[dest] = (notes[-1],)
            _remove_entry(dest)
            _build(path, arch, dest, announce)
            problem = entry_problem(dest, sha256)
            if problem is not None:
                raise CheckpointError(
                    f"the model cache in {folder} does not read back what was written ({problem})."
                )
    try:
        meta = _meta(dest)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"the cached model of {path.name} has a damaged record ({exc}).") from None
    if meta.arch != arch:
        raise CheckpointError(f"checkpoint {path.name} holds {meta.arch_name} weights, not {arch}.")
    info = ModelInfo(meta, path, sha256, size, fmt)
    compiled = dest / "compiled"
    return CachedModel(info, dest / "model.xml", compiled if _writable(dest) else None, tuple(notes))


def _remove_entry(dest: Path) -> None:
    """Remove what is at an entry's place (a folder, or a file or link put there), before it is built."""
    if dest.is_symlink() or (dest.exists() and not dest.is_dir()):
        dest.unlink(missing_ok=True)
    else:
        shutil.rmtree(dest, ignore_errors=True)


def _writable(folder: Path) -> bool:
    return os.access(folder, os.W_OK | os.X_OK)


# -- OpenVINO's compiled kernels ---------------------------------------------------------------------


def _read_digests(folder: Path) -> dict[str, Any]:
    try:
        data = json.loads((folder / KERNEL_DIGESTS).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def check_kernels(folder: Path) -> None:
    """Before OpenVINO reads its compiled kernels from ``folder``: delete every file that is not the one
    OpenVINO wrote (unknown, or not matching its recorded digest), so that it compiles them again."""
    if not folder.is_dir():
        return
    digests = _read_digests(folder)
    for path in folder.iterdir():
        if path.name == KERNEL_DIGESTS or not path.is_file():
            continue
        try:
            sound = digests.get(path.name) == file_sha256(path)
        except OSError:
            sound = False
        if not sound:
            path.unlink(missing_ok=True)


def record_kernels(folder: Path) -> None:
    """After OpenVINO compiled into ``folder``: record the digest of each kernel file it wrote."""
    if not folder.is_dir():
        return
    digests = _read_digests(folder)
    changed = False
    for path in folder.iterdir():
        if path.name != KERNEL_DIGESTS and path.is_file() and path.name not in digests:
            digests[path.name] = file_sha256(path)
            changed = True
    if changed:
        tmp = folder / f".{KERNEL_DIGESTS}.{os.getpid()}.tmp"
        try:
            tmp.write_text(json.dumps(digests))
            os.replace(tmp, folder / KERNEL_DIGESTS)
        except OSError:
            tmp.unlink(missing_ok=True)  # not kept: they are compiled again next time
