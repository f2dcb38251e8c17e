"""A job's identity, described once: its inputs, checkpoints, device and libraries, used both for the
fingerprint a resume checks and for ``run.json``.

The fingerprint is plain JSON kept in ``progress.json``: the inputs (path, size and modification time
of every file, not their bytes, which would mean reading a whole drive), every setting that changes a
frame's row or messages, the checkpoints' sha256s (hashed once, as they were loaded), the device and
precision the networks run with, and the versions of the libraries that compute or encode the
outputs. A resume compares it field by field and names the first that differs.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import platform
import re
import sys
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

from fusion.errors import FusionConfigError
from fusion.learned_rule import check_algorithms, read_rule
from fusion.registry import get_algorithms, provenance
from fusion.rules import describe_rule
from inference.hardware import Placement
from inference.meta import ModelInfo
from job.config import JobConfig
from job.options import in_fingerprint, sections
from job.result import JobError
from reports.run_json import json_safe

PROJECT = "atlascar-roadconf"
#: The project's dependencies that compute no output: its progress bar, its scheduler, its plots (the
#: report, drawn again from the outputs at every finish), the labelling loop's COCO masks (after the
#: job). Every other dependency is in the fingerprint.
COMPUTE_NO_OUTPUT: frozenset[str] = frozenset({"tqdm", "distributed", "matplotlib", "joblib", "pycocotools"})


def dependencies() -> tuple[str, ...]:
    """The distributions the installed project needs (its ``pyproject.toml``'s ``dependencies``, not its
    extras'), as its metadata lists them; read from ``pyproject.toml`` when it is not installed."""
    try:
        requirements = metadata.requires(PROJECT) or []
    except metadata.PackageNotFoundError:
        import tomllib

        pyproject = Path(__file__).resolve().parents[1] / "pyproject.toml"
        requirements = tomllib.loads(pyproject.read_text())["project"]["dependencies"]
    names = (re.split(r"[\s;<>=!~\[(]", r, maxsplit=1)[0] for r in requirements if "extra ==" not in r)
    return tuple(sorted({n.lower() for n in names if n}))


def _files(path: Path, leave_out: Path | None) -> Iterator[Path]:
    """The files of an input, in a fixed order; none under ``leave_out`` (the job's own ``--out``)."""
    if not path.is_dir():
        if path.exists():
            yield path
        return
    skip = None if leave_out is None else os.path.realpath(leave_out)
    found = []
    for folder, dirs, files in os.walk(path):
        dirs[:] = [d for d in dirs if os.path.realpath(os.path.join(folder, d)) != skip]
        found.extend(Path(folder, f) for f in files)
    yield from sorted(f for f in found if f.is_file())


def describe_input(path: Path | str, leave_out: Path | str | None = None) -> dict[str, Any]:
    """An input as it is on disk: resolved path, kind (file, directory, missing), file count, total size
    and a digest of the listing (each file's relative name, size and modification time), which changes
    when any file does. A folder inside it at ``leave_out`` is not part of it: an ``--out`` inside an
    input folder holds the job's own outputs, which change while it runs."""
    p = Path(path)
    listing = hashlib.sha256()
    count = size = 0
    for f in _files(p, None if leave_out is None else Path(leave_out)):
        st = f.stat()
        name = f.relative_to(p).as_posix() if p.is_dir() else f.name
        listing.update(f"{name}\0{st.st_size}\0{st.st_mtime_ns}\n".encode("utf-8", "surrogateescape"))
        count += 1
        size += st.st_size
    kind = "directory" if p.is_dir() else "file" if p.is_file() else "missing"
    return {
        "path": str(p.resolve()),
        "kind": kind,
        "files": count,
        "size_bytes": size if kind != "missing" else None,
        "listing": listing.hexdigest(),
    }


def _canonical(name: str) -> str:
    """A distribution's name as PEP 503 compares names (``opencv_python_headless`` is
    ``opencv-python-headless``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _wheel_versions() -> dict[str, str]:
    """The versions of the distributions installed as wheels, by canonical name, from the names of
    their ``NAME-VERSION.dist-info`` folders on ``sys.path`` (the first on the path wins, as for an
    import): ~1 ms, where ``metadata.version`` parses each distribution's whole ``METADATA`` file (20-40
    ms for the project's dependencies, on the job's thread while the networks compile)."""
    found: dict[str, str] = {}
    for folder in sys.path:
        try:
            entries = os.scandir(folder or ".")
        except OSError:  # a missing folder or a zip on the path: nothing listed there
            continue
        with entries:
            for entry in entries:
                if entry.name.endswith(".dist-info"):
                    name, _, version = entry.name[: -len(".dist-info")].partition("-")
                    if version[:1].isdigit():  # not an old installer's unescaped NAME-WITH-DASHES-VERSION
                        found.setdefault(_canonical(name), version)
    return found


def library_versions(names: Iterable[str] | None = None) -> dict[str, str | None]:
    """Installed versions of ``names`` (default: the project's dependencies) plus the project's own,
    Python's and the platform; ``None`` for a name not installed."""
    names = dependencies() if names is None else names
    out: dict[str, str | None] = {
        PROJECT: project_version(),  # what made the outputs: a comparison of two runs says it (issue 40)
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
    wheels = _wheel_versions()
    for name in names:
        out[name] = wheels.get(_canonical(name))
        if out[name] is None:  # not a wheel's folder (an egg, a zip): the metadata says
            with contextlib.suppress(metadata.PackageNotFoundError):
                out[name] = metadata.version(name)
    return out


def project_version() -> str | None:
    try:
        return metadata.version(PROJECT)
    except metadata.PackageNotFoundError:
        return None


def describe_device(place: Placement) -> dict[str, Any]:
    """Where the networks run: the device, the runtime and precision, the CPU threads, the frames in
    flight and, for CUDA, the GPU."""
    info: dict[str, Any] = {
        "name": place.device,
        "runtime": place.runtime,
        "precision": place.precision,
        **({"precision_asked": place.asked_precision} if place.asked_precision else {}),
        "threads": place.threads,
        "batch_size": place.batch_size,
        "cpu_count": os.cpu_count(),
    }
    if place.device == "cuda":
        import torch

        info["gpu"] = torch.cuda.get_device_name(place.device)
    return info


def output_settings(config: JobConfig) -> dict[str, Any]:
    """``config.settings()`` as JSON, less the settings that change no output (each declares whether it
    does, ``common.settings.Setting.output``: how progress is shown, decode-ahead depth, the report's
    drawing, the checkpoints' paths (their sha256s are in), the threads (the device part has the number
    resolved), the device and runtime as asked (the device part has what they resolved to), the CPU
    stages' worker processes)."""
    where = sections(type(config))  # the config's own classes: a setting added to one is seen
    out: dict[str, Any] = {}
    for stage, values in json_safe(config.settings()).items():
        out[stage] = {k: v for k, v in values.items() if in_fingerprint(f"{stage}.{k}", where)}
    return out


@dataclass(frozen=True, slots=True)
class JobIdentity:
    """What a job runs on, described once (see the module docstring)."""

    inputs: list[dict[str, Any]]
    checkpoints: dict[str, dict[str, Any]]
    device: dict[str, Any]
    libraries: dict[str, str | None]
    #: The algorithms taking part, in order, each with what computed it (``fusion.registry.provenance``).
    algorithms: list[dict[str, Any]] = field(default_factory=list)
    #: The rule that made the map (``fusion.rules.describe_rule``): for run.json, the report, the MCAP.
    fusion_rule: dict[str, Any] = field(default_factory=dict)

    def fingerprint(self, config: JobConfig) -> dict[str, Any]:
        """The fingerprint of a job about to run ``config`` on this identity."""
        # a kernel update between crash and resume changes no output: the platform is left out, as are
        # the libraries that compute none
        left_out = {"platform", *COMPUTE_NO_OUTPUT}
        libraries = {k: v for k, v in self.libraries.items() if k not in left_out}
        found = {
            "inputs": self.inputs,
            "settings": output_settings(config),
            "checkpoints": {name: c["sha256"] for name, c in self.checkpoints.items()},
            "algorithms": [{k: a.get(k) for k in ("name", "version")} for a in self.algorithms],
            "device": {k: self.device.get(k) for k in ("name", "runtime", "precision", "gpu", "threads")},
            "libraries": libraries,
        }
        if self.fusion_rule.get("sha256"):  # the learned rule's file, by its content
            found["fusion_model"] = self.fusion_rule["sha256"]
        return found


def identify_job(
    config: JobConfig, models: Mapping[str, ModelInfo], placement: Placement, leave_out: Path | None = None
) -> JobIdentity:
    """Describe ``config``'s inputs on disk and the networks' checkpoints and placement (``OSError`` when
    an input cannot be listed). ``leave_out`` (default the job's ``out_dir``): the outputs' folder, never
    part of an input (a fleet's, inside a drive folder, holds the other drives' outputs too)."""
    skip = config.out_dir if leave_out is None else leave_out
    checkpoints = {name: model.describe() for name, model in models.items()}
    algorithms = [
        provenance(a, checkpoints) for a in get_algorithms(config.fusion.algorithms, config.postproc)
    ]
    return JobIdentity(
        inputs=[describe_input(p, leave_out=skip) for p in config.inputs],
        checkpoints=checkpoints,
        device=describe_device(placement),
        libraries=library_versions(),
        algorithms=algorithms,
        fusion_rule=fusion_rule_of(config, algorithms),
    )


def fusion_rule_of(config: JobConfig, algorithms: list[dict[str, Any]]) -> dict[str, Any]:
    """The job's fusion rule described (``fusion.rules.describe_rule``); a learned rule's file that
    cannot be read, or was fitted on other algorithms (``algorithms``: the job's provenance), is one
    sentence (``JobError``)."""
    fusion = config.fusion
    try:
        if fusion.model is not None:
            check_algorithms(read_rule(fusion.model), algorithms, fusion.model)
        return describe_rule(fusion.rule, fusion.model)
    except FusionConfigError as exc:
        raise JobError(str(exc)) from None


def leaves(value: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """Nested settings as (``section.field``, value) pairs: what the differences of two runs name."""
    if isinstance(value, Mapping):
        for key in value:
            yield from leaves(value[key], f"{prefix}.{key}" if prefix else str(key))
    else:
        yield prefix, value


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


class Difference(str):
    """What differs between two fingerprints, as words for a sentence; ``settings``: the places
    (``section.field``) of the settings it names, which a command line calls by their flags
    (``common.settings.naming``) and the Python API by these places."""

    settings: tuple[str, ...] = ()


def _said(text: str, *settings: str) -> Difference:
    said = Difference(text)
    said.settings = settings
    return said


def _what(name: str, old: Any, new: Any) -> Difference:
    then_now = f"({_short(old)} then, {_short(new)} now)"
    if name.startswith("settings."):
        place = name.removeprefix("settings.")
        return _said(f"the setting {place} changed {then_now}", place)
    if name.startswith("checkpoints."):
        return _said(
            f"the {name.removeprefix('checkpoints.')} checkpoint is another file (its sha256 differs)"
        )
    if name.startswith("device."):
        return _said(
            f"the device the networks run on changed ({name.removeprefix('device.')}: {then_now[1:]}"
        )
    if name.startswith("algorithms"):
        return _said(f"the algorithms or their versions changed {then_now}")
    if name.startswith("libraries."):
        return _said(f"the installed {name.removeprefix('libraries.')} changed {then_now}")
    return _said(f"{name} changed {then_now}")


def difference(old: Mapping[str, Any], new: Mapping[str, Any]) -> Difference | None:
    """What differs between two fingerprints (``Difference``); ``None`` when they are equal."""
    old_inputs, new_inputs = list(old.get("inputs", [])), list(new.get("inputs", []))
    if len(old_inputs) != len(new_inputs):
        return _said(f"the number of inputs changed ({len(old_inputs)} then, {len(new_inputs)} now)")
    for i, (a, b) in enumerate(zip(old_inputs, new_inputs, strict=True)):
        if a.get("path") != b.get("path"):
            return _said(f"input {i + 1} is another path ({a.get('path')} then, {b.get('path')} now)")
        if a != b:
            return _said(
                f"the input {b.get('path')} changed since (its files, size or modification time differ)"
            )
    rest = lambda fp: {k: v for k, v in fp.items() if k != "inputs"}  # noqa: E731
    before, after = dict(leaves(rest(old))), dict(leaves(rest(new)))
    for name in [*before, *(k for k in after if k not in before)]:
        if before.get(name) != after.get(name):
            return _what(name, before.get(name), after.get(name))
    return None
