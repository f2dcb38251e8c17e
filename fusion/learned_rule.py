"""The learned fusion rule: C per pixel from every algorithm's regions at once, by a model fitted to labels.

The paper's rules weigh one region at a time (``fusion.rules``); a map rule sees all the algorithms'
regions together, through the features of ``fusion.map_features``. ``learned`` is one: a logistic
model, C = 1 / (1 + exp(-(b + w · x))), fitted by ``roadconf train fusion`` (``training.fusion_fit``)
and read from its rule file. Applying it needs no pickle and no scikit-learn: the file is JSON.

The rule file (``FORMAT``): ``model`` (``type`` "logistic", ``coefficients`` one per feature, on the
features as they are, and ``intercept``), ``features`` (their names), ``algorithms`` (each ``name``
with its ``checkpoint_sha256`` or its ``version``: what made the regions it was fitted on),
``labels_sha256``, ``jobs`` (each job's folder and fingerprint digest), ``sklearn_version``,
``cross_validation`` (the figures ``train fusion`` printed), and ``body_sha256``: the sha256 of the
canonical JSON (sorted keys, no spaces, UTF-8) of everything else. A file that is not such, or whose
digest does not match, is refused in one sentence (``FusionRuleFileError``); so is one whose
algorithms are not the job's (``check_algorithms``).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fusion.errors import FusionConfigError
from fusion.map_features import PER_ALGORITHM, Cells, feature_names, frame_cells
from fusion.plug_ins import shown

#: The map rule's name (``--fusion-rule learned --fusion-model RULE.json``).
LEARNED = "learned"
#: The rule file's format, a version string.
FORMAT = "roadconf-fusion-rule/1"
#: A rule file larger than this is not one (a logistic rule is a few kilobytes).
MAX_BYTES = 4 << 20
_MODELS = ("logistic",)


class FusionRuleFileError(FusionConfigError):
    """A rule file that cannot be used, in one sentence."""


def canonical_json(value: Any) -> bytes:
    """``value`` as the digest sees it: sorted keys, no spaces, UTF-8."""
    return json.dumps(
        value, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False
    ).encode()


def body_digest(body: Mapping[str, Any]) -> str:
    """The sha256 of a rule file's body (everything but ``body_sha256``)."""
    return hashlib.sha256(canonical_json({k: v for k, v in body.items() if k != "body_sha256"})).hexdigest()


def sealed(body: Mapping[str, Any]) -> dict[str, Any]:
    """``body`` with its ``format`` and ``body_sha256``: a rule file's content."""
    out = {**body, "format": FORMAT}
    return {**out, "body_sha256": body_digest(out)}


@dataclass(frozen=True, slots=True)
class LearnedRule:
    """A rule file read and checked: its algorithms (in its features' order), coefficients and
    intercept, the file's sha256 and its whole content."""

    algorithms: tuple[dict[str, Any], ...]
    coefficients: np.ndarray
    intercept: float
    sha256: str
    document: dict[str, Any]

    @property
    def algorithm_names(self) -> tuple[str, ...]:
        return tuple(a["name"] for a in self.algorithms)

    def confidence(self, cells: Cells) -> np.ndarray:
        """The map (float32 H×W in [0, 1]) of a frame's cells: each region's part of b + w · x is one
        number, laid down through its label layer, and the row's is added per row."""
        per = len(PER_ALGORITHM)
        w = self.coefficients
        w_covering, w_row = w[-2], w[-1]
        z = np.full(cells.shape, np.float32(self.intercept), np.float32)
        for k, algorithm in enumerate(cells.algorithms):
            part = algorithm.table @ w[k * per : (k + 1) * per]
            part[1:] += w_covering
            part[0] = 0.0
            z += part.astype(np.float32)[algorithm.labels]
        z += (np.float32(w_row) * cells.rows())[:, None]
        np.negative(z, out=z)
        np.exp(np.clip(z, -80.0, 80.0, out=z), out=z)
        z += 1.0
        return np.reciprocal(z, out=z)

    def probability(self, features: np.ndarray) -> np.ndarray:
        """The model's C for rows of features (``fusion.map_features.feature_names``' columns)."""
        z = features @ self.coefficients + self.intercept
        return 1.0 / (1.0 + np.exp(-np.clip(z, -80.0, 80.0)))


def _refuse(path: Path, why: str) -> FusionRuleFileError:
    return FusionRuleFileError(f"the fusion rule file {shown(str(path))} {why}.")


def _finite_numbers(value: Any) -> bool:
    return isinstance(value, list) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value
    )


def rule_from_document(document: Any, path: Path, sha256: str = "") -> LearnedRule:
    """A rule file's parsed JSON checked into a ``LearnedRule`` (``FusionRuleFileError`` otherwise)."""
    if not isinstance(document, dict):
        raise _refuse(path, "is not a JSON object")
    if document.get("format") != FORMAT:
        raise _refuse(
            path, f"is not a rule file of this version ({FORMAT}; it says {document.get('format')!r})"
        )
    if document.get("body_sha256") != body_digest(document):
        raise _refuse(path, "was changed after it was written (its body_sha256 does not match its content)")
    algorithms = document.get("algorithms")
    if (
        not isinstance(algorithms, list)
        or not algorithms
        or not all(isinstance(a, dict) and isinstance(a.get("name"), str) for a in algorithms)
        or len({a["name"] for a in algorithms}) != len(algorithms)
    ):
        raise _refuse(path, "names no algorithms (a list of distinct names)")
    names = [a["name"] for a in algorithms]
    if document.get("features") != feature_names(names):
        raise _refuse(path, "has features other than this version's (fusion.map_features)")
    model = document.get("model")
    if not isinstance(model, dict) or model.get("type") not in _MODELS:
        raise _refuse(path, f"holds no model this version applies ({', '.join(_MODELS)})")
    coefficients, intercept = model.get("coefficients"), model.get("intercept")
    if not _finite_numbers(coefficients) or len(coefficients) != len(document["features"]):
        raise _refuse(path, "has no finite coefficient for each feature")
    if not _finite_numbers([intercept]):
        raise _refuse(path, "has no finite intercept")
    return LearnedRule(
        tuple(algorithms), np.asarray(coefficients, np.float64), float(intercept), sha256, document
    )


_read: dict[tuple[str, int, int], LearnedRule] = {}


def read_rule(path: str | Path) -> LearnedRule:
    """The rule file at ``path``, checked (see the module docstring); read once per process and change."""
    path = Path(path)
    try:
        stat = path.stat()
        key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
        if key in _read:
            return _read[key]
        if not path.is_file():
            raise _refuse(path, "is not a file")
        if stat.st_size > MAX_BYTES:
            raise _refuse(path, f"is {stat.st_size:,} bytes: too large for a rule file")
        data = path.read_bytes()
    except OSError as exc:
        raise _refuse(path, f"cannot be read ({exc.strerror or exc})") from None
    try:
        document = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        raise _refuse(path, "is not JSON") from None
    rule = rule_from_document(document, path, hashlib.sha256(data).hexdigest())
    _read[key] = rule
    return rule


def _made_by(entry: Mapping[str, Any]) -> tuple[str, Any]:
    """What made an algorithm's regions: its checkpoint's sha256 for a network's, else its version."""
    if entry.get("checkpoint_sha256"):
        return "checkpoint_sha256", entry["checkpoint_sha256"]
    return "version", entry.get("version")


def algorithm_entry(provenance: Mapping[str, Any]) -> dict[str, Any]:
    """A rule file's entry of an algorithm, from its run.json provenance (``fusion.registry.provenance``)."""
    key, value = _made_by(provenance)
    return {"name": provenance["name"], key: value}


def check_algorithms(rule: LearnedRule, job: Sequence[Mapping[str, Any]], path: str | Path) -> None:
    """``FusionRuleFileError`` unless the job's algorithms (their provenance) are the rule's: the same
    names, each made by the same checkpoint or version."""
    theirs = {a["name"]: a for a in job}
    if set(theirs) != set(rule.algorithm_names):
        raise _refuse(
            Path(path),
            f"was fitted on {', '.join(rule.algorithm_names)}, and the job's algorithms are "
            f"{', '.join(theirs)}",
        )
    for entry in rule.algorithms:
        key, value = _made_by(entry)
        now = _made_by(theirs[entry["name"]])
        if now != (key, value):
            said = "checkpoint" if key == "checkpoint_sha256" else "version"
            raise _refuse(
                Path(path),
                f"was fitted on {entry['name']}'s {said} {str(value)[:12]}…, "
                f"not the job's ({str(now[1])[:12]}…)",
            )


def learned_map(
    rule: LearnedRule, regions: Mapping[str, Sequence[tuple[np.ndarray, float]]], shape: tuple[int, int]
) -> np.ndarray:
    """The learned rule's map of a frame's regions ((mask, solidity) per algorithm, at the map's shape)."""
    return rule.confidence(frame_cells(regions, rule.algorithm_names, shape))


__all__ = [
    "FORMAT",
    "LEARNED",
    "FusionRuleFileError",
    "LearnedRule",
    "algorithm_entry",
    "body_digest",
    "canonical_json",
    "check_algorithms",
    "learned_map",
    "read_rule",
    "rule_from_document",
    "sealed",
]
