"""``FrameRecord``: everything the outputs need about one image message, as one frozen row.

The batch job builds one record per image message considered (processed or failed) and hands it to the
writers. A record holds the raw network masks (stored in the Parquet so fusion can be re-run without the
networks), the post-processing counts and region lists, the fused confidence map, per-stage timings, the
input image (for the MCAP) and the overlay geometry in the input image's pixel coordinates.

Conventions
-----------
- ``algorithms`` names the algorithms that took part, in order (``fusion.registry``); each
  ``region_source`` entry is one of them, their regions grouped in that order (ENet's first, then
  LaneNet's lane polygons left to right, by default). The count columns that predate the registry
  (``enet_regions``, ``lanenet_lanes``, ``lanenet_lines``) agree with them.
- ``confidence_mean``, ``confidence_nonzero`` and ``has_map`` are derived from ``confidence`` so they can
  never disagree with it: a frame "has a map" when some pixel has a confidence above 0.
- A record whose ``status`` is not ``"ok"`` carries no masks; the writers store nulls for its results.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from fusion.contract import points_problem
from fusion.registry import DEFAULT_ALGORITHMS, algorithm_info, lane_source, legacy_columns
from inference.meta import ENET, LANENET
from ingest.frame import FrameInfo
from reports.errors import RecordError

#: Pipeline stages with a timing column ``t_<stage>_ms`` in the Parquet, in pipeline order.
STAGES: tuple[str, ...] = ("decode", "preprocess", ENET, LANENET, "cluster", "postproc", "fusion")
#: Each algorithm's count columns that predate the registry: {algorithm: {"regions"|"lines": column}}.
_LEGACY: dict[str, dict[str, str]] = {}
for _column, (_name, _what) in legacy_columns().items():
    _LEGACY.setdefault(_name, {})[_what] = _column


@dataclass(frozen=True, slots=True, eq=False, kw_only=True)
class FrameRecord(FrameInfo):
    """One row of ``frames.parquet`` and the MCAP messages of one frame: the message's ``FrameInfo``
    (identity and status) and the results. See the module docstring."""

    #: ENet's road class (bool, or uint8 where non-zero = road) at ENet's output size, e.g. 512×1024.
    enet_road: np.ndarray | None = None
    #: LaneNet's binary argmax (uint8 0/1) at its output size, 256×512, before any row is cleared.
    lanenet_binary: np.ndarray | None = None
    #: uint8 lane cluster id + 1 after the top rows are cleared, before blob removal; 0 = none.
    lanenet_instances: np.ndarray | None = None
    #: Fused road confidence C_M, float32 in [0, 1], at the output resolution (default 256×512).
    confidence: np.ndarray | None = None
    #: The algorithms that took part, in order (their names, ``fusion.registry``).
    algorithms: tuple[str, ...] = DEFAULT_ALGORITHMS
    enet_regions: int = 0
    lanenet_lines: int = 0
    lanenet_lanes: int = 0
    region_source: tuple[str, ...] = ()
    region_area: tuple[int, ...] = ()
    region_solidity: tuple[float, ...] = ()
    region_weight: tuple[float, ...] = ()
    #: The lane source found more lanes than the lane limit of post-processing (the frame is suspect).
    over_lane_limit: bool = False
    #: The algorithm whose lanes ``ego_lane``, ``line_fit`` and ``over_lane_limit`` are about: the first
    #: of ``algorithms`` whose regions are lanes (None: none; default: found from ``algorithms``).
    lane_source: str | None = None
    #: The index among the lane source's lanes of the vehicle's own (under the bottom centre), or None.
    ego_lane: int | None = None
    #: Per lane line, left to right: its fit x = c0 + c1·y + c2·y² in input pixels.
    line_fit: tuple[tuple[float, ...], ...] = ()
    #: Per lane line: the (top, bottom) rows it covers, in input pixels.
    line_rows: tuple[tuple[float, float], ...] = ()
    #: The lane pixels exceeded the mean-shift point cap: a sample was clustered, the rest
    #: assigned to the nearest mode.
    cluster_capped: bool = False
    #: The frame went through the networks in its session's first batch: its times include the
    #: runtime's one-off set-up.
    warm_up: bool = False
    #: Milliseconds per stage, keys from ``STAGES``; a stage not run is simply absent.
    timings_ms: Mapping[str, float] = field(default_factory=dict)
    #: The input frame, BGR uint8 H×W×3, for the MCAP's ``T/image``; None for failed frames.
    image: np.ndarray | None = None
    #: The input frame's own JPEG bytes, when it came as one: ``T/image`` carries them as they are.
    jpeg: bytes | None = None
    #: Per algorithm: its regions' outlines in the order of its regions (ENet's road outlines, lane
    #: polygons left to right), each a (K, 2) float array of (x, y) in input pixels.
    outlines: Mapping[str, tuple[np.ndarray, ...]] = field(default_factory=dict)
    #: Per algorithm: the lines it drew its regions from (lane lines left to right), (K, 2) point
    #: strips in input pixels.
    lines: Mapping[str, tuple[np.ndarray, ...]] = field(default_factory=dict)
    #: Each pair of algorithms' agreement, the IoU of their roads ("a|b": IoU, ``fusion.agreement``).
    agreement_iou: Mapping[str, float] = field(default_factory=dict)
    #: The lowest of ``agreement_iou`` (None with fewer than two algorithms).
    agreement_min: float | None = None
    #: Where the algorithms disagree, float32 in [0, 1] per pixel of the map (``fusion.agreement``).
    disagreement: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("region_source", "region_area", "region_solidity", "region_weight"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        for name in ("line_fit", "line_rows"):
            object.__setattr__(self, name, tuple(tuple(float(v) for v in c) for c in getattr(self, name)))
        object.__setattr__(self, "algorithms", tuple(self.algorithms))
        for name in ("outlines", "lines"):
            given = getattr(self, name).items()
            geometry = {a: tuple(_points(p, name, self) for p in group) for a, group in given}
            object.__setattr__(self, name, geometry)
        object.__setattr__(self, "agreement_iou", {str(k): float(v) for k, v in self.agreement_iou.items()})
        object.__setattr__(self, "timings_ms", dict(self.timings_ms))
        if self.lane_source is None and (self.ego_lane is not None or self.line_fit):
            object.__setattr__(self, "lane_source", lane_source(self.algorithms))
        _validate(self)

    @property
    def algorithm_regions(self) -> dict[str, int]:
        """Regions per algorithm, in the algorithms' order (0 for one that found none)."""
        return {a: self.region_source.count(a) for a in self.algorithms}

    @property
    def disagreement_mean(self) -> float | None:
        """Mean of the per-pixel disagreement, or None without it."""
        return None if self.disagreement is None else float(self.disagreement.mean(dtype=np.float64))

    @property
    def confidence_mean(self) -> float | None:
        """Mean of C_M over the map, or None without a map array."""
        return None if self.confidence is None else float(self.confidence.mean(dtype=np.float64))

    @property
    def confidence_nonzero(self) -> float | None:
        """Fraction of map pixels with C_M > 0, or None without a map array."""
        if self.confidence is None:
            return None
        return float(np.count_nonzero(self.confidence) / self.confidence.size)

    @property
    def has_map(self) -> bool:
        """True when the frame got a confidence map, i.e. some pixel is above 0."""
        return self.confidence is not None and bool(np.any(self.confidence > 0))

    @classmethod
    def of(cls, info: FrameInfo, **results: Any) -> FrameRecord:
        """A record of the message ``info`` (an ingest ``Frame``: its image and JPEG are kept) with
        ``results``."""
        pixels = {"image": getattr(info, "image", None), "jpeg": getattr(info, "jpeg", None)}
        return cls(**info.info_fields(), **{**pixels, **results})

    def failed(self, status: str, error: str) -> FrameRecord:
        """The same frame recorded as failed at a later stage: results dropped, image and timings kept."""
        info = replace(self.info, status=status, error=error)
        kept = {"image": self.image, "jpeg": self.jpeg, "warm_up": self.warm_up}
        kept["algorithms"] = self.algorithms
        return FrameRecord.of(info, timings_ms=self.timings_ms, **kept)


def _points(value: Any, name: str, rec: FrameRecord) -> np.ndarray:
    problem = points_problem(value)  # fusion's own check: what fusion passes, the writers store
    if problem:
        raise RecordError(f"{rec.key}: an entry of {name} {problem}")
    return np.asarray(value, dtype=np.float64)


def _mask(arr: np.ndarray | None, name: str, rec: FrameRecord, dtypes: Sequence[type]) -> None:
    if arr is None:
        return
    if not isinstance(arr, np.ndarray) or arr.ndim != 2 or arr.size == 0:
        raise RecordError(f"{rec.key}: {name} must be a non-empty 2-D array")
    if arr.dtype.type not in dtypes:
        allowed = "/".join(np.dtype(d).name for d in dtypes)
        raise RecordError(f"{rec.key}: {name} must be {allowed}, got {arr.dtype}")


def _validate(rec: FrameRecord) -> None:
    if not rec.status:
        raise RecordError(f"{rec.key}: status must be 'ok' or an error kind, not empty")
    if rec.index < 0:
        raise RecordError(f"{rec.key}: index must be >= 0")
    _mask(rec.enet_road, "enet_road", rec, (np.bool_, np.uint8))
    _mask(rec.lanenet_binary, "lanenet_binary", rec, (np.uint8, np.bool_))
    _mask(rec.lanenet_instances, "lanenet_instances", rec, (np.uint8,))
    _mask(rec.confidence, "confidence", rec, (np.float32, np.float64))
    _mask(rec.disagreement, "disagreement", rec, (np.float32,))
    if rec.confidence is not None:
        lo, hi = float(rec.confidence.min()), float(rec.confidence.max())
        if not (lo >= 0.0 and hi <= 1.0):  # also rejects NaN
            raise RecordError(f"{rec.key}: confidence must lie in [0, 1], got [{lo}, {hi}]")
    binary = rec.lanenet_binary
    if binary is not None and binary.dtype == np.uint8 and binary.max() > 1:
        raise RecordError(f"{rec.key}: lanenet_binary must hold 0/1")
    if rec.image is not None:
        img = rec.image
        if (
            not isinstance(img, np.ndarray)
            or img.ndim != 3
            or img.shape[2] != 3
            or img.dtype != np.uint8
            or img.size == 0
        ):
            raise RecordError(f"{rec.key}: image must be a non-empty BGR uint8 H×W×3 array")
    lengths = {len(rec.region_source), len(rec.region_area), len(rec.region_solidity), len(rec.region_weight)}
    if len(lengths) != 1:
        raise RecordError(f"{rec.key}: region_source/area/solidity/weight need one entry per region each")
    _check_regions(rec)
    unknown = sorted(set(rec.timings_ms) - set(STAGES))
    if unknown:
        raise RecordError(f"{rec.key}: unknown timing stage {unknown[0]!r}; stages are {', '.join(STAGES)}")
    if not rec.ok and any(
        m is not None for m in (rec.enet_road, rec.lanenet_binary, rec.lanenet_instances, rec.confidence)
    ):
        raise RecordError(f"{rec.key}: a failed frame ({rec.status}) must not carry masks")


def _check_regions(rec: FrameRecord) -> None:
    """Regions named by the frame's algorithms, grouped in their order, as the counts say; lines, line
    fits and the ego lane those of the lane source."""
    bad = [s for s in rec.region_source if s not in rec.algorithms]
    if bad:
        names = " or ".join(repr(a) for a in rec.algorithms)
        raise RecordError(f"{rec.key}: region_source entries must be {names}, got {bad[0]!r}")
    unknown = [a for a in (*rec.outlines, *rec.lines) if a not in rec.algorithms]
    if unknown:
        raise RecordError(f"{rec.key}: outlines or lines of {unknown[0]!r}, not one of its algorithms")

    def count(name: str) -> int:  # a count column where one predates the registry, else the regions'
        column = _LEGACY.get(name, {}).get("regions")
        return int(getattr(rec, column)) if column else rec.region_source.count(name)

    if rec.region_source != tuple(a for a in rec.algorithms for _ in range(count(a))):
        phrase = " then ".join(f"{count(a)} {algorithm_info(a).label} ones" for a in rec.algorithms)
        raise RecordError(f"{rec.key}: regions must be {phrase}, got {list(rec.region_source)}")
    source = rec.lane_source
    if source is not None and source not in rec.algorithms:
        raise RecordError(f"{rec.key}: lane_source {source!r} is not one of its algorithms")
    column = _LEGACY.get(source or "", {}).get("lines")
    lines = int(getattr(rec, column)) if column else len(rec.lines.get(source or "", ()))
    if (rec.line_fit and len(rec.line_fit) != lines) or len(rec.line_rows) != len(rec.line_fit):
        raise RecordError(f"{rec.key}: line_fit and line_rows need one entry per lane line each")
    lanes = count(source) if source is not None else 0
    if rec.ego_lane is not None and not 0 <= rec.ego_lane < lanes:
        raise RecordError(f"{rec.key}: ego_lane {rec.ego_lane} is not one of the {lanes} lanes")
