"""A classical ego-lane detector, no network: the fusion's third algorithm.

The paper's related work describes classical lane detectors in three steps; this one follows them,
with few parameters, each a physical size or share (``fusion.lane_markings`` and
``fusion.ego_boundaries`` hold the pure functions and say why each value is what it is):

1. Pre-processing: the BGR frame is shrunk to 640 columns (``WORK_WIDTH``; smaller frames are kept
   as they are), and only the road between the horizon (``HORIZON``, 40 % of the height) and the
   top of the car's bonnet is looked at (a band at the bottom much darker than the road ahead, as
   the ATLASCAR2's in the Aveiro frames; TuSimple's frames have none).
2. Feature extraction: marking pixels are paint, brighter than the asphalt beside them and
   narrower than a lane line can be (a white top-hat of the mean of the red and green channels,
   where white and yellow paint are both bright and grey asphalt is not); the probabilistic Hough
   transform joins them into straight segments, each scored by its mean contrast.
3. Model fitting: the segments' vanishing point (where the segments slanting down-left and those
   slanting down-right cross most); the segments that point at it, grouped by where their rays
   from it meet the road's bottom row, one group per boundary, the one with the most paint of those
   closer than the narrowest lane; the nearest boundary left of the camera's column and the nearest
   right of it, fitted as curves x(y) (``postproc.lane_fit.fit_line``, robust), bound the ego lane.
   The pair must meet near the vanishing point in the rows of a forward camera's horizon, hold the
   bottom centre between them, and be as wide as a lane (its width over its height below the
   vanishing point is, on flat ground, the lane's width over the camera's height); else the next
   nearest boundaries are tried.

It is honest: when that fails (one boundary only, none, boundaries that do not meet where a road's
would, a lane too narrow or too wide) it returns no region rather than a guess. It is deterministic
(OpenCV's probabilistic Hough seeds its generator the same way on every call) and fast (about 5-10
ms per 1280×720 frame, ``benchmarks/bench_classical.py``). It sees painted lines only: a lane
bounded by raised pavement markers (Botts' dots), a kerb alone or nothing (a roundabout) gets no
region; the region is the ego lane's only, it never claims the lanes beside it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import cv2
import numpy as np

from fusion.detection import Detection
from fusion.ego_boundaries import EgoLane, find_ego_lane
from fusion.lane_markings import (
    HORIZON,
    bonnet_top,
    marking_pixels,
    paint_contrast,
    segment_contrast,
    segments,
    working_image,
)
from fusion.registry import register
from postproc.config import PostprocConfig
from postproc.errors import PostprocInputError
from postproc.region import Region

CLASSICAL = "classical"
#: Frames smaller than this (pixels, either side) show no lane a detector could trust.
MIN_SIZE = 32


def check_image(image: object) -> np.ndarray:
    """A BGR frame: a non-empty H×W×3 uint8 array; raises ``PostprocInputError`` otherwise."""
    if not isinstance(image, np.ndarray) or image.ndim != 3 or image.shape[2] != 3 or image.size == 0:
        shape = getattr(image, "shape", None)
        raise PostprocInputError(f"the classical detector needs an H×W×3 BGR image, got shape {shape}.")
    if image.dtype != np.uint8:
        raise PostprocInputError(f"the classical detector needs a uint8 image, got dtype {image.dtype}.")
    return image


def detect_ego_lane(bgr: np.ndarray) -> tuple[EgoLane | None, tuple[int, int]]:
    """The ego lane of a BGR frame at the working resolution, and that resolution's (H, W); None
    for no plausible lane."""
    small = working_image(check_image(bgr))
    height, width = small.shape[:2]
    if min(height, width) < MIN_SIZE:
        return None, (height, width)
    bottom = bonnet_top(cv2.cvtColor(small, cv2.COLOR_BGR2GRAY)) - 1
    top = int(HORIZON * height)
    if bottom - top < MIN_SIZE // 4:
        return None, (height, width)
    contrast = paint_contrast(small, top, bottom + 1)
    segs = segments(marking_pixels(contrast))
    paint = segment_contrast(contrast, segs)
    return find_ego_lane(segs, paint, (height, width), bottom), (height, width)


@dataclass(frozen=True, slots=True)
class ClassicalEgoLane:
    """The classical ego lane as a road algorithm (``fusion.detection.RoadAlgorithm``): one region
    (the ego lane) or none, at the working resolution, with its two boundaries as lines (left,
    right) and their fitted curves; ``ego = 0`` when it has the region."""

    name: str = CLASSICAL
    needs: tuple[str, ...] = ("image",)
    label: ClassVar[str] = "classical"
    #: White: apart from ENet's green and the lane colours (``fusion.registry.describe``).
    color: ClassVar[tuple[float, float, float, float]] = (1.0, 1.0, 1.0, 1.0)
    plot_color: ClassVar[str] = "#4a4e69"
    #: Its region is a lane, bounded by two lines: a lane source where LaneNet does not take part.
    lanes: ClassVar[bool] = True

    def detect(self, inputs: Mapping[str, Any]) -> Detection:
        lane, shape = detect_ego_lane(inputs["image"])
        if lane is None:
            return Detection([], shape)
        region = Region(source=self.name, mask=lane.mask(), outline=lane.outline())
        return Detection([region], shape, lane.strips(), line_fits=[lane.left, lane.right], ego=0)


@register(CLASSICAL)
def classical_ego_lane(config: PostprocConfig) -> ClassicalEgoLane:
    """The registry's factory: the detector has no setting of post-processing's."""
    return ClassicalEgoLane()
