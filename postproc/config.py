"""Settings of the post-processing stage, in one place (paper, sections 3.4)."""

from __future__ import annotations

from dataclasses import dataclass

from inference.config import DEFAULT_HORIZON_FRACTION
from postproc.errors import PostprocConfigError

#: The ways lane lines become lanes (``PostprocConfig.lane_method``).
LANE_METHODS: tuple[str, ...] = ("robust", "paper")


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
    - ``max_lanes = 3``: a frame whose LaneNet output gives more lanes than this (i.e. more than
      ``max_lanes + 1`` lines) is flagged as a probable false detection (the paper's limit).
    - ``lane_method = "robust"``: how lines become lanes. ``"paper"`` is the paper's exactly (lines
      sorted by centroid x, four-corner polygons between neighbours); ``"robust"`` splits a cluster
      holding several lines, fits each line x(y), orders lines at the bottom row and builds lanes
      that follow both curves and never cross (``postproc.robust_lanes``).
    - ``lane_fit_degree = 2``: degree of every line's robust fit x(y) (both methods fit lines).
    - ``track_gate = 0.05``, ``track_max_missed = 3``: lane tracks (``postproc.tracks``): the farthest
      a line may be from a track's curve to continue it, as a fraction of the image's width (64 px at
      1280), and the frames a track lives on unseen.
    """

    horizon_fraction: float = DEFAULT_HORIZON_FRACTION
    min_blob_pixels_ref: float = 4500
    ref_size: tuple[int, int] = (1280, 720)
    connectivity: int = 8
    max_lanes: int = 3
    lane_method: str = "robust"
    lane_fit_degree: int = 2
    track_gate: float = 0.05
    track_max_missed: int = 3

    def __post_init__(self) -> None:
        if not 0.0 <= self.horizon_fraction < 1.0:
            raise PostprocConfigError(f"horizon_fraction must be in [0, 1), got {self.horizon_fraction}.")
        if self.min_blob_pixels_ref < 0:
            raise PostprocConfigError(f"min_blob_pixels_ref must be >= 0, got {self.min_blob_pixels_ref}.")
        if len(self.ref_size) != 2 or min(self.ref_size) <= 0:
            raise PostprocConfigError(f"ref_size must be a positive (width, height), got {self.ref_size}.")
        if self.connectivity not in (4, 8):
            raise PostprocConfigError(f"connectivity must be 4 or 8, got {self.connectivity}.")
        if self.max_lanes < 0:
            raise PostprocConfigError(f"max_lanes must be >= 0, got {self.max_lanes}.")
        if self.lane_method not in LANE_METHODS:
            raise PostprocConfigError(
                f"lane_method must be one of {', '.join(LANE_METHODS)}, got {self.lane_method!r}."
            )
        if not 0 < self.track_gate <= 1:
            raise PostprocConfigError(f"track_gate must be in (0, 1], got {self.track_gate}.")
        if self.track_max_missed < 0:
            raise PostprocConfigError(f"track_max_missed must be >= 0, got {self.track_max_missed}.")
        if not 0 <= self.lane_fit_degree <= 3:
            raise PostprocConfigError(f"lane_fit_degree must be 0 to 3, got {self.lane_fit_degree}.")

    def min_blob_pixels(self, shape: tuple[int, ...]) -> float:
        """The small-blob threshold for a mask of ``shape`` (H, W): the reference scaled by area."""
        height, width = shape[:2]
        ref_w, ref_h = self.ref_size
        return self.min_blob_pixels_ref * (width * height) / (ref_w * ref_h)


DEFAULT_POSTPROC = PostprocConfig()
"""The defaults above, shared as the default argument of the pipeline functions."""
