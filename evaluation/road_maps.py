"""The maps a finished job's frames are scored by: those it stored, and those made again from its stored
masks with the job's own post-processing and settings (its run.json's).

- ``fused``: C as stored (``confidence_png``); ``temporal``: C_T as stored (``confidence_temporal_png``);
- ``alone:<algorithm>``: C with that algorithm alone (N = 1), under the job's rule;
- ``only:<algorithm>``: the union of its regions, 0 or 1;
- ``rule:<rule>``: C of all the job's algorithms under that rule; ``rule:learned:RULE.json`` under the
  learned rule of that file (``fusion.learned_rule``), which must have been fitted on the job's
  algorithms.

Every map is 8-bit, round(255·C) as the job stores C. An algorithm that reads the frame (``classical``,
an image plug-in) sees it as the job's MCAP holds it (JPEG-compressed), so its maps, and every
``rule:`` map it takes part in, are marked ``approximate``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.errors import EvaluationError
from fusion.confidence import confidence_layers
from fusion.config import FusionConfig
from fusion.errors import FusionConfigError, FusionError
from fusion.frame import detect_all
from fusion.learned_rule import LEARNED, check_algorithms, read_rule
from fusion.registry import get_algorithms
from fusion.rules import check_rule_name
from job.config import JobConfig
from job.refusion_settings import from_source
from job.result import JobError
from postproc.errors import PostprocError
from postproc.region import Region
from reports.image_codec import confidence_to_u8
from reports.parquet_reader import StoredMasks

FUSED, TEMPORAL = "fused", "temporal"
#: What a stored map is read from.
STORED_COLUMNS = {FUSED: "confidence_png", TEMPORAL: "confidence_temporal_png"}


@dataclass(frozen=True, slots=True)
class MapSpec:
    """A map's name and whether it is only approximately what the job would make (see the docstring)."""

    name: str
    approximate: bool = False


class MapMaker:
    """The maps of one job (its run.json ``run``): ``specs`` names them; ``recomputed(masks, image)`` makes
    those that are not stored for one frame."""

    def __init__(self, run: Mapping[str, Any], folder: Path, rules: Sequence[str], recompute: bool) -> None:
        try:
            config = from_source(run, JobConfig(inputs=(), out_dir=folder), {}, folder)
        except JobError as exc:
            raise EvaluationError(str(exc)) from None
        self.postproc, self.fusion = config.postproc, config.fusion
        # one algorithm's map alone: under the job's rule, or the paper's where the job's is a map rule
        self.alone = replace(self.fusion, rule="solidity", model=None) if self.fusion.model else self.fusion
        self.recompute = recompute
        self.algorithms: list[Any] = []
        self.rules = {rule: self._rule_config(rule, run) for rule in rules}
        if recompute:
            try:
                self.algorithms = get_algorithms(self.fusion.algorithms, self.postproc)
            except FusionConfigError as exc:
                raise EvaluationError(
                    f"the job's algorithms cannot be made here to recompute its maps ({exc}); score its "
                    "stored maps alone with --stored-only"
                ) from None
        self.reads_frames = [a.name for a in self.algorithms if "image" in a.needs]
        specs = [MapSpec(FUSED), MapSpec(TEMPORAL)]
        if recompute:
            for a in self.algorithms:
                approximate = a.name in self.reads_frames
                specs += [MapSpec(f"alone:{a.name}", approximate), MapSpec(f"only:{a.name}", approximate)]
            specs += [MapSpec(f"rule:{r}", bool(self.reads_frames)) for r in self.rules]
        self.specs = specs

    def _rule_config(self, rule: str, run: Mapping[str, Any]) -> FusionConfig:
        """The fusion settings of a ``rule:`` map: the job's, under that rule."""
        name, _, model = rule.partition(":")
        try:
            check_rule_name(name)
            if name != LEARNED:
                if model:
                    raise FusionConfigError(f"only the learned rule takes a file ({rule!r}).")
                return replace(self.fusion, rule=name, model=None)
            if not model:
                raise FusionConfigError("the learned rule is named with its file: learned:RULE.json.")
            check_algorithms(read_rule(model), run.get("algorithms") or [], model)
            return replace(self.fusion, rule=name, model=Path(model))
        except FusionConfigError as exc:
            raise EvaluationError(str(exc)) from None

    @property
    def names(self) -> list[str]:
        return [spec.name for spec in self.specs]

    def detections(self, masks: StoredMasks, image: np.ndarray | None) -> dict[str, list[Region]]:
        """Each of the job's algorithms' regions in one ok frame, made again from its stored masks (and
        frame); ``EvaluationError`` where the job's post-processing or an algorithm refuses them."""
        inputs = {
            "enet_road": masks.enet_road,
            "lanenet_binary": masks.lanenet_binary,
            "lanenet_instances": masks.lanenet_instances,
        }
        if image is not None:
            inputs["image"] = image
        try:
            found = detect_all({k: v for k, v in inputs.items() if v is not None}, self.algorithms)
        except (FusionError, PostprocError) as exc:
            raise EvaluationError(str(exc)) from None
        return {name: list(detection.regions) for name, detection in found.items()}

    def recomputed(self, masks: StoredMasks, image: np.ndarray | None) -> dict[str, np.ndarray]:
        """The recomputed maps of one ok frame, by name (8-bit, at the job's output size); ``EvaluationError``
        where the job's post-processing or an algorithm refuses the frame's masks."""
        if not self.recompute:
            return {}
        everything = self.detections(masks, image)
        try:
            out: dict[str, np.ndarray] = {}
            for name, regions in everything.items():
                alone, _, roads = confidence_layers({name: regions}, self.alone)
                out[f"alone:{name}"] = confidence_to_u8(alone)
                out[f"only:{name}"] = roads[name].astype(np.uint8) * np.uint8(255)
            for rule, fusion in self.rules.items():
                fused, _, _ = confidence_layers(everything, fusion)
                out[f"rule:{rule}"] = confidence_to_u8(fused)
        except (FusionError, PostprocError) as exc:
            raise EvaluationError(str(exc)) from None
        return out
