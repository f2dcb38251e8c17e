"""What a road algorithm is and what it returns for one frame.

A road algorithm is a small object with a ``name``, the frame inputs it ``needs`` (``"image"``, the
BGR frame, or a network's output such as ``"enet_road"`` and ``"lanenet_instances"``:
``fusion.registry.FRAME_INPUTS``) and ``detect(inputs)`` returning what it found in one frame as a
``Detection``: its road regions (each a mask at the algorithm's own working resolution, with an
outline for drawing) and any lines it drew them from. ``fusion.contract`` holds every ``Detection`` to
what fusion and the outputs rely on; ``fusion.registry`` names the algorithms.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from postproc.lane_fit import LineFit
from postproc.region import Region


@dataclass(frozen=True, slots=True, eq=False)
class Detection:
    """What one algorithm found in one frame.

    ``regions``: its road regions in the order it ranks them; ``shape``: (H, W) of the resolution it
    worked at (of every region mask, outline and line); ``lines``: point strips (K, 2) of (x, y) it
    drew the regions from (LaneNet's lane lines, left to right), for drawing; ``line_fits``: those
    lines as curves x(y), where it fits them; ``ego``: the index of the region the vehicle is in, when
    it knows; ``over_limit``: it found more than is plausible (LaneNet: more lanes than the road can
    have).
    """

    regions: list[Region]
    shape: tuple[int, int]
    lines: list[np.ndarray] = field(default_factory=list)
    line_fits: list[LineFit] = field(default_factory=list)
    ego: int | None = None
    over_limit: bool = False


@runtime_checkable
class RoadAlgorithm(Protocol):
    """An algorithm that returns road regions for a frame (see the module docstring)."""

    @property
    def name(self) -> str: ...

    @property
    def needs(self) -> tuple[str, ...]: ...

    def detect(self, inputs: Mapping[str, Any]) -> Detection:
        """What it finds in one frame's ``inputs`` (keys: at least ``needs``); no regions for none."""
        ...
