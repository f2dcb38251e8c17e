"""Settings of the fusion stage, in one place (paper, section 3.5)."""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from pathlib import Path

from common.settings import named, setting
from fusion.errors import FusionConfigError
from fusion.learned_rule import LEARNED
from fusion.plug_ins import shown
from fusion.registry import DEFAULT_ALGORITHMS, check_algorithms
from fusion.rules import BUILT_IN_RULES, check_rule_name, rule_names

#: Where the fusion settings act: wherever frames are fused, from the networks or re-run.
_FUSES = ("run", "fleet", "rerun")

#: The built-in rules (``fusion.rules``; plug-ins add theirs).
RULES = tuple(BUILT_IN_RULES)


@dataclass(frozen=True, slots=True)
class FusionConfig:
    """How road representations are weighted and summed into the confidence map.

    - ``algorithms = ("enet", "lanenet")``: the algorithms taking part, in order, by their registered
      names (``fusion.registry``: ``classical`` and any plug-in's too); N is their number.
    - ``rule = "solidity"``: each region weighs w_i = s_i / N (s_i its solidity, N the number of
      representations taking part), the paper's method. ``"uniform"``: w_i = 1 / N, the older method
      the paper improves on; ``"learned"``: C per pixel from every algorithm's regions by the model of
      ``model``, a rule file of ``roadconf train fusion`` (``fusion.learned_rule``); a plug-in's rule by
      its name (``fusion.rules``).
    - ``model = None``: the learned rule's file (its sha256, not its path, is in a job's fingerprint).
    - ``output_size = (512, 256)`` (width, height): resolution of the map, LaneNet's working size;
      every region mask is resized to it with nearest-neighbour first, and its area and solidity are
      measured there (so all regions are measured in the same pixels, whatever their source).
    - ``count_empty = True``: an algorithm that ran but returned no region still counts in N. The map's
      scale is then the same in every frame: when LaneNet finds no lane (the paper's roundabouts) the
      map rests on ENet alone and its maximum is s/2 <= 0.5, i.e. "one of two algorithms says road".
      With ``False``, N counts only algorithms that returned a region, and an ENet-only map reaches s.
    - ``temporal_alpha = 0.5``: the temporal map's weight of the current frame,
      C_T(t) = α·C_M(t) + (1 − α)·C_T(t−1) (``fusion.temporal``); 1 makes C_T = C_M.
    - ``temporal_reset_periods = 3.0``: a gap in time of more than this many frame periods restarts
      the temporal map.
    """

    algorithms: tuple[str, ...] = setting(
        DEFAULT_ALGORITHMS,
        flag="--algorithms",
        metavar="NAME[,NAME...]",
        commands=_FUSES,
        help="the road algorithms taking part, in order, N their number: enet, lanenet (the paper's two), "
        "classical (a classical ego-lane detector, no network) or an installed plug-in's (entry-point "
        "group roadconf.algorithms)",
    )
    rule: str = setting(
        "solidity",
        flag="--fusion-rule",
        metavar="RULE",
        commands=_FUSES,
        help="weight of a region: solidity (its solidity / N, the paper's), uniform (1 / N, the older "
        "method), learned (C per pixel from all the regions by a rule fitted to labels: roadconf train "
        "fusion; with --fusion-model) or an installed plug-in's (entry-point group roadconf.fusion_rules)",
    )
    model: Path | None = setting(
        None,
        flag="--fusion-model",
        metavar="RULE.json",
        commands=_FUSES,
        output=False,  # its sha256 is in the fingerprint: a rule file moved is the same rule
        help="the learned rule's file (--fusion-rule learned), written by roadconf train fusion",
    )
    output_size: tuple[int, int] = (512, 256)
    count_empty: bool = True
    temporal_alpha: float = 0.5
    temporal_reset_periods: float = 3.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "algorithms", tuple(self.algorithms))
        if self.model is not None:  # as run.json gives it back: text
            object.__setattr__(self, "model", Path(self.model))
        check_algorithms(self.algorithms)  # its sentences name algorithms, not the setting
        if self.rule not in BUILT_IN_RULES:  # a plug-in's that does not load: the job's to say (exit 3)
            try:
                check_rule_name(self.rule)
            except FusionConfigError:
                close = difflib.get_close_matches(str(self.rule), rule_names(), n=1, cutoff=0.5)
                hint = f"; did you mean {close[0]}?" if close else "."
                message = f"rule must be one of {', '.join(rule_names())}, got {shown(self.rule)}{hint}"
                raise named(FusionConfigError(message), "rule") from None
        if self.rule == LEARNED and self.model is None:
            message = "rule learned needs model: the file roadconf train fusion writes."
            raise named(FusionConfigError(message), "rule", "model")
        if self.model is not None and self.rule != LEARNED:
            message = f"model is for rule learned only, and rule is {shown(self.rule)}."
            raise named(FusionConfigError(message), "model", "rule")
        if len(self.output_size) != 2 or min(self.output_size) <= 0:
            message = f"output_size must be a positive (width, height), got {self.output_size}."
            raise named(FusionConfigError(message), "output_size")
        if not 0.0 < self.temporal_alpha <= 1.0:
            message = f"temporal_alpha must be in (0, 1], got {self.temporal_alpha}."
            raise named(FusionConfigError(message), "temporal_alpha")
        if not self.temporal_reset_periods >= 1.0:  # also NaN
            message = f"temporal_reset_periods must be at least 1, got {self.temporal_reset_periods}."
            raise named(FusionConfigError(message), "temporal_reset_periods")


DEFAULT_FUSION = FusionConfig()
"""The defaults above, shared as the default argument of the fusion functions."""
