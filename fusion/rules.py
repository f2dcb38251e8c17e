"""How much a region weighs in the map: the fusion rules, registered once by name.

The paper weighs each region by its solidity over the number of algorithms, w_i = s_i / N
(``solidity``), and compares it with the older w_i = 1 / N (``uniform``); it names other shape
descriptors and weightings as the next step. A rule is an object with a ``name`` and
``weight(mask, solidity, n) -> float`` (the region's mask at the map's resolution, its solidity there,
N); a weight above 1 / N is held to 1 / N, so the map stays in [0, 1] whatever the rule.

Third-party rules register through the entry-point group ``roadconf.fusion_rules``
(``NAME = module:factory``, ``factory()`` returning the rule), as algorithms do (``fusion.registry``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from fusion.errors import FusionConfigError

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
_plugged: dict[str, FusionRule] = {}


def _plug_ins() -> dict[str, object]:
    from importlib.metadata import entry_points  # only for a rule that is not built in

    return {ep.name: ep for ep in entry_points(group=RULES_GROUP) if ep.name not in BUILT_IN_RULES}


def rule_names() -> tuple[str, ...]:
    """Every rule that can be named: the built-in ones, then the installed plug-ins'."""
    return (*BUILT_IN_RULES, *sorted(_plug_ins()))


def get_rule(name: str) -> FusionRule:
    """The rule named ``name``; raises ``FusionConfigError`` (one sentence, naming the rules there
    are) for a name no rule has, or a plug-in that does not load."""
    if name in BUILT_IN_RULES:
        return BUILT_IN_RULES[name]
    if name in _plugged:
        return _plugged[name]
    found = _plug_ins().get(name)
    if found is None:
        raise FusionConfigError(f"unknown fusion rule {name!r}; the rules are {', '.join(rule_names())}.")
    try:
        rule = found.load()()  # type: ignore[attr-defined]
    except Exception as exc:  # a plug-in's import or factory failing is its own, said in one sentence
        raise FusionConfigError(f"the fusion rule plug-in {name!r} does not load: {type(exc).__name__}: "
                                f"{exc}") from None  # fmt: skip
    if not isinstance(rule, FusionRule):
        raise FusionConfigError(f"the fusion rule plug-in {name!r} gives no rule (a name and weight()).")
    _plugged[name] = rule
    return rule


__all__ = ["BUILT_IN_RULES", "RULES_GROUP", "FusionRule", "SolidityRule", "UniformRule", "get_rule",
           "rule_names"]  # fmt: skip
