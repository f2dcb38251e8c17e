"""Settings of the post-processing stage, in one place (paper, sections 3.4)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

from common.horizon import DEFAULT_HORIZON_FRACTION
from common.settings import named, setting
from postproc.errors import PostprocConfigError

LaneMethod = Literal["robust", "paper"]
#: The ways lane lines become lanes (``PostprocConfig.lane_method``).
LANE_METHODS: tuple[str, ...] = get_args(LaneMethod)
#: Where the post-processing settings act: wherever frames are fused, from the networks or re-run.
_FUSES = ("run", "fleet", "rerun")


#: The robust method judges lanes by ENet's road only where ENet sees the frame's road: one of its
#: lanes at least this share road (``postproc.off_road_lanes``).
SEES_THE_ROAD = 0.5


@dataclass(frozen=True, slots=True)
class PostprocConfig:
    """How the networks' raw masks are cleaned before they become road regions and lane lines.

    Defaults reproduce the paper and the original LaneNet code:

    - ``horizon_fraction = 50/256``: rows above this fraction of the height are cleared in both models'
      masks, and LaneNet's lane pixels there are not clustered (the original LaneNet code zeroes rows
      0-49 of 256: lines converge there and the top is sky). The one setting of the horizon: the batch
      job gives it to the networks' runner too.
    - ``min_blob_pixels_ref = 4500`` at ``ref_size = (1280, 720)`` (0.49 % of the frame): connected regions
      smaller than this are removed; the threshold is scaled by area to the resolution a mask is worked at
      (2,560 px for ENet at 1024×512, 640 px for LaneNet at 512×256).
    - ``connectivity = 8``: neighbourhood of the connected-region analysis (4 or 8).
    - ``max_lanes = None``: no lane limit. Given N, a frame whose LaneNet output gives more than N
      lanes is flagged as a probable false detection. The paper used 3, the most lanes of its own
      roads; a real highway has more (the TuSimple clip shows five), so a limit is a fact about a drive
      and is only applied when given.
    - ``lane_method = "robust"``: how lines become lanes. ``"paper"`` is the paper's exactly (lines
      sorted by centroid x, four-corner polygons between neighbours); ``"robust"`` splits a cluster
      holding several lines, fits each line x(y), orders lines at the bottom row and builds lanes
      that follow both curves and never cross (``postproc.robust_lanes``).
    - ``lane_fit_degree = 2``: degree of every line's robust fit x(y) (both methods fit lines).
    - ``off_road_share = 0.05``: in the robust method, an outer lane of which ENet calls less than this
      share road is not a lane (``postproc.off_road_lanes``; 0: every lane kept).
    - ``track_gate = 0.05``, ``track_max_missed = 3``: lane tracks (``postproc.tracks``): the farthest
      a line may be from a track's curve to continue it, as a fraction of the image's width (64 px at
      1280), and the frames a track lives on unseen.
    """

    horizon_fraction: float = DEFAULT_HORIZON_FRACTION
    min_blob_pixels_ref: float = 4500
    ref_size: tuple[int, int] = (1280, 720)
    connectivity: int = 8
    max_lanes: int | None = setting(
        None,
        flag="--max-lanes",
        metavar="N",
        commands=_FUSES,
        default_text="no limit",
        help="flag frames where LaneNet finds more than N lanes, as a probable false detection: a fact "
        "about the drive's roads (the paper's were at most 3 lanes wide)",
    )
    lane_method: LaneMethod = setting(
        "robust",
        flag="--lane-method",
        commands=(*_FUSES, "eval"),
        help="how lane lines become lanes: robust (a cluster holding two lines split, every line fitted "
        "x(y), lanes that follow both curves and never cross, the ego lane marked) or paper (the paper's "
        "exactly: lines by centroid, four-corner polygons)",
    )
    lane_fit_degree: int = 2
    off_road_share: float = 0.05
    track_gate: float = 0.05
    track_max_missed: int = 3

    def __post_init__(self) -> None:
        checks = (
            ("horizon_fraction", 0.0 <= self.horizon_fraction < 1.0, "must be in [0, 1)"),
            ("min_blob_pixels_ref", self.min_blob_pixels_ref >= 0, "must be >= 0"),
            (
                "ref_size",
                len(self.ref_size) == 2 and min(self.ref_size) > 0,
                "must be a positive (width, height)",
            ),
            ("connectivity", self.connectivity in (4, 8), "must be 4 or 8"),
            ("max_lanes", self.max_lanes is None or self.max_lanes >= 1, "must be at least 1"),
            ("lane_method", self.lane_method in LANE_METHODS, f"must be one of {', '.join(LANE_METHODS)}"),
            ("off_road_share", 0 <= self.off_road_share < SEES_THE_ROAD, f"must be in [0, {SEES_THE_ROAD})"),
            ("track_gate", 0 < self.track_gate <= 1, "must be in (0, 1]"),
            ("track_max_missed", self.track_max_missed >= 0, "must be >= 0"),
            ("lane_fit_degree", 0 <= self.lane_fit_degree <= 3, "must be 0 to 3"),
        )
        for name, sound, rule in checks:
            if not sound:
                raise named(PostprocConfigError(f"{name} {rule}, got {getattr(self, name)!r}."), name)

    def min_blob_pixels(self, shape: tuple[int, ...]) -> float:
        """The small-blob threshold for a mask of ``shape`` (H, W): the reference scaled by area."""
        height, width = shape[:2]
        ref_w, ref_h = self.ref_size
        return self.min_blob_pixels_ref * (width * height) / (ref_w * ref_h)


DEFAULT_POSTPROC = PostprocConfig()
"""The defaults above, shared as the default argument of the pipeline functions."""
