"""How much a region weighs in the map: the fusion rules, registered once by name.

The paper weighs each region by its solidity over the number of algorithms, w_i = s_i / N
(``solidity``), and compares it with the older w_i = 1 / N (``uniform``); it names other shape
descriptors and weightings as the next step. A rule is an object with a ``name`` and
``weight(mask, solidity, n) -> float`` (the region's mask at the map's resolution, its solidity there,
N); a weight above 1 / N is held to 1 / N, so the map stays in [0, 1] whatever the rule.

A map rule computes C per pixel from every algorithm's regions at once instead: ``learned``
(``fusion.learned_rule``, fitted to labels) is one; its regions keep the paper's s / N as their
weight, for reference.

Third-party rules register through the entry-point group ``roadconf.fusion_rules``
(``NAME = module:factory``, ``factory()`` returning the rule), as algorithms do (``fusion.registry``);
a plug-in's ``weight`` sees a read-only mask, and what it raises or returns that is not a number is
that frame's error (``fusion.contract``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from fusion import plug_ins
from fusion.errors import FusionConfigError
from fusion.learned_rule import LEARNED, read_rule

RULES_GROUP = "roadconf.fusion_rules"


@runtime_checkable
class FusionRule(Protocol):
    """A region's weight from its shape (see the module docstring)."""

    @property
    def name(self) -> str: ...

    def weight(self, mask: np.ndarray, solidity: float, n: int) -> float: ...


@dataclass(frozen=True, slots=True)
class SolidityRule:
    """The paper's: w = s / N."""

    name: str = "solidity"

    def weight(self, mask: np.ndarray, solidity: float, n: int) -> float:
        return solidity / n


@dataclass(frozen=True, slots=True)
class UniformRule:
    """The older method's: w = 1 / N, whatever the region's shape."""

    name: str = "uniform"

    def weight(self, mask: np.ndarray, solidity: float, n: int) -> float:
        return 1.0 / n


BUILT_IN_RULES: dict[str, FusionRule] = {rule.name: rule for rule in (SolidityRule(), UniformRule())}
#: The rules that make the whole map (``fusion.learned_rule``), not a region's weight.
MAP_RULES: tuple[str, ...] = (LEARNED,)
_plugged: dict[str, FusionRule] = {}


def _plug_ins() -> dict[str, Any]:
    return plug_ins.entry_points(RULES_GROUP, BUILT_IN_RULES)


def plug_in_notes() -> list[str]:
    """What the user should hear about rule entry points that are not offered (``fusion.plug_ins``)."""
    return plug_ins.notes(RULES_GROUP, BUILT_IN_RULES)


def rule_names() -> tuple[str, ...]:
    """Every rule that can be named: the built-in ones, the map rules, then the installed plug-ins'."""
    return (*BUILT_IN_RULES, *MAP_RULES, *sorted(_plug_ins()))


def check_rule_name(name: str) -> None:
    """Raise ``FusionConfigError`` (one sentence, naming the rules there are) unless a rule is named
    ``name``; whether a plug-in's loads is ``get_rule``'s to say."""
    if name not in BUILT_IN_RULES and name not in MAP_RULES and name not in _plug_ins():
        raise FusionConfigError(
            f"unknown fusion rule {plug_ins.shown(name)}; the rules are {', '.join(rule_names())}."
        )


def _check_plug_in(name: str, rule: Any) -> FusionRule:
    if not isinstance(rule, FusionRule) or not callable(getattr(rule, "weight", None)):
        raise FusionConfigError(f"the fusion rule plug-in {name!r} gives no rule (a name and weight()).")
    return rule


def get_rule(name: str) -> FusionRule:
    """The rule named ``name`` (a map rule's regions weigh as the paper's); raises ``FusionConfigError``
    (one sentence, naming the rules there are) for a name no rule has, or a plug-in that does not load."""
    if name in BUILT_IN_RULES:
        return BUILT_IN_RULES[name]
    if name in MAP_RULES:
        return BUILT_IN_RULES["solidity"]
    if name not in _plugged:
        check_rule_name(name)
        ep = _plug_ins()[name]
        _plugged[name] = plug_ins.load("fusion rule", name, ep, lambda made: _check_plug_in(name, made))
    return _plugged[name]


def describe_rule(name: str, model: str | Path | None = None) -> dict[str, Any]:
    """What made a job's map, for run.json, the report and the MCAP: the rule's name and kind (a
    region's weight, or the whole map), and for the learned rule its file, the file's sha256 and its
    body's (``fusion.learned_rule``)."""
    if name not in MAP_RULES:
        return {"name": name, "kind": "region"}
    out: dict[str, Any] = {"name": name, "kind": "map"}
    if model is not None:
        rule = read_rule(model)
        out.update(
            model=str(Path(model).resolve()), sha256=rule.sha256, body_sha256=rule.document["body_sha256"]
        )
    return out


__all__ = [
    "BUILT_IN_RULES",
    "MAP_RULES",
    "RULES_GROUP",
    "FusionRule",
    "SolidityRule",
    "UniformRule",
    "check_rule_name",
    "describe_rule",
    "get_rule",
    "plug_in_notes",
    "rule_names",
]
