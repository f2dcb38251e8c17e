"""What an algorithm or a fusion rule hands back, held to what fusion and the outputs rely on.

The one check of an algorithm's results: fusion applies it to every ``Detection`` (a frame whose
algorithm breaks it becomes that frame's ``fusion_error``) and the writers apply its points check to
what they store (``reports.records``), so nothing fusion accepts is refused later, where a failure would
be the job's and ``--resume`` would repeat it. Third-party code (a plug-in's ``detect``, a rule's
``weight``) runs under ``third_party``: whatever it raises, ``sys.exit`` included, is that frame's
error naming it; Ctrl-C stays a stop. Stored geometry is bounded: an outline or line of more than
``MAX_POINTS`` points is simplified (``bounded_points``).
"""

from __future__ import annotations

import contextlib
import numbers
from collections.abc import Iterator
from typing import Any

import cv2
import numpy as np

from fusion.detection import Detection
from fusion.errors import FusionError, FusionInputError
from postproc.errors import PostprocError
from postproc.lane_fit import LineFit
from postproc.region import Region

#: The most points a stored outline or line keeps (the MCAP's annotations and the Parquet's geometry):
#: a built-in region's outline has tens to a few hundred; a plug-in's million-point one is simplified.
MAX_POINTS = 1000


def points_problem(points: Any) -> str | None:
    """Why ``points`` is not an outline or a line ((K, 2) finite (x, y) points; K = 0, nothing to draw,
    as ``postproc.region.outline_of`` gives for an empty mask), or None."""
    try:
        arr = np.asarray(points)
    except (TypeError, ValueError):
        return "is not an array of points"
    if arr.ndim != 2 or arr.shape[1] != 2:
        return f"is not (K, 2) points (its shape is {arr.shape})"
    if arr.dtype == np.bool_ or not np.issubdtype(arr.dtype, np.number):
        return f"holds {arr.dtype}, not numbers"
    if not np.all(np.isfinite(arr)):
        return "has a non-finite coordinate"
    return None


def bounded_points(points: np.ndarray, closed: bool) -> np.ndarray:
    """``points`` (K, 2) float32 with at most ``MAX_POINTS``: as they are when within it, else simplified
    (Douglas-Peucker, the tolerance doubled from 1 pixel until within it)."""
    points = np.asarray(points, np.float32)
    tolerance = 1.0
    while len(points) > MAX_POINTS:
        points = cv2.approxPolyDP(points.reshape(-1, 1, 2), tolerance, closed).reshape(-1, 2)
        tolerance *= 2.0
    return points


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)


def _region(region: Any, name: str, shape: tuple[int, int]) -> Region:
    if getattr(region, "source", None) != name:
        raise FusionInputError(f"algorithm {name!r} returned a region whose source is not {name!r}.")
    mask = getattr(region, "mask", None)
    if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != shape:
        raise FusionInputError(
            f"algorithm {name!r} returned a region whose mask is not a bool array of its shape {shape}."
        )
    outline = getattr(region, "outline", None)
    problem = points_problem(outline)
    if problem:
        raise FusionInputError(f"algorithm {name!r} returned a region whose outline {problem}.")
    bounded = bounded_points(outline, closed=True)
    if isinstance(region, Region) and bounded is outline:
        return region
    return Region(source=name, mask=mask, outline=bounded)


def checked_detection(detection: Any, name: str) -> Detection:
    """``detection`` as fusion and the outputs rely on it (its geometry bounded); raises
    ``FusionInputError`` (one sentence naming the algorithm) for what is not."""
    if not isinstance(detection, Detection):
        what = type(detection).__name__
        raise FusionInputError(f"algorithm {name!r} returned {what}, not a fusion.Detection.")
    shape = detection.shape
    if not isinstance(shape, tuple | list) or len(shape) != 2 or not all(_is_int(v) and v > 0 for v in shape):
        raise FusionInputError(f"algorithm {name!r} returned a Detection whose shape is not (H, W) > 0.")
    shape = (int(shape[0]), int(shape[1]))
    for field in ("regions", "lines", "line_fits"):
        if not isinstance(getattr(detection, field), list | tuple):
            what = type(getattr(detection, field)).__name__
            raise FusionInputError(f"algorithm {name!r} returned {field} as a {what}, not a list.")
    regions = [_region(region, name, shape) for region in detection.regions]
    lines = []
    for line in detection.lines:
        problem = points_problem(line)
        if problem:
            raise FusionInputError(f"algorithm {name!r} returned a line that {problem}.")
        lines.append(bounded_points(line, closed=False))
    fits = list(detection.line_fits)
    if not all(isinstance(fit, LineFit) for fit in fits) or len(fits) not in (0, len(lines)):
        raise FusionInputError(
            f"algorithm {name!r} returned line_fits that are not one postproc.LineFit per line."
        )
    if not isinstance(detection.over_limit, bool | np.bool_):
        what = type(detection.over_limit).__name__
        raise FusionInputError(f"algorithm {name!r} returned over_limit as a {what}, not a bool.")
    ego = detection.ego
    if ego is not None and not (_is_int(ego) and 0 <= ego < len(regions)):
        raise FusionInputError(f"algorithm {name!r} named ego region {ego!r} of its {len(regions)}.")
    ego = None if ego is None else int(ego)
    return Detection(regions, shape, lines, fits, ego, bool(detection.over_limit))


def checked_weight(value: Any, rule: str) -> float:
    """A rule's weight as a finite float; raises ``FusionInputError`` naming the rule otherwise."""
    if not isinstance(value, numbers.Real) or isinstance(value, bool | np.bool_):
        shown = repr(value) if len(repr(value)) <= 40 else f"a {type(value).__name__}"
        raise FusionInputError(f"the fusion rule {rule!r} returned {shown}, not a number.")
    weight = float(value)
    if not np.isfinite(weight):
        raise FusionInputError(f"the fusion rule {rule!r} gave a weight that is not a number.")
    return weight


@contextlib.contextmanager
def third_party(what: str) -> Iterator[None]:
    """Run a plug-in's code for one frame: what it raises (``sys.exit`` too, never taken for the job's
    own ending) becomes ``FusionInputError`` "``what`` failed on this frame: ..."; numpy's warnings
    about its arithmetic are not printed (its result is checked instead)."""
    try:
        with np.errstate(all="ignore"):
            yield
    except (FusionError, PostprocError):  # a sentence of ours already
        raise
    except (Exception, SystemExit) as error:
        why = f"{type(error).__name__}: {error}"
        if isinstance(error, SystemExit):
            why = f"it called sys.exit({error.code!r})"
        elif _wrote_into_inputs(error):
            why = f"it tried to change its inputs, which are read-only (copy what it changes): {why}"
        raise FusionInputError(f"{what} failed on this frame: {why}") from None


def _wrote_into_inputs(error: BaseException) -> bool:
    text = str(error).lower()
    writes = ("read-only", "readonly", "does not support item assignment", "not writable")
    return isinstance(error, TypeError | ValueError | cv2.error) and any(w in text for w in writes)


__all__ = [
    "MAX_POINTS",
    "bounded_points",
    "checked_detection",
    "checked_weight",
    "points_problem",
    "third_party",
]
