"""Settings of the synthetic drive generator, in one frozen dataclass.

A scene is described in metres, radians and colours, independent of the image size; these settings say
how scenes are drawn at random (ranges), how the ground truth is drawn (line thickness, range) and how a
drive is written (rate, topics).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from synthetic.errors import SyntheticError

TUSIMPLE_H_SAMPLES_720 = tuple(range(160, 720, 10))
"""TuSimple's label rows of a 1280x720 frame; other sizes use these rows scaled to their height."""


@dataclass(frozen=True, slots=True)
class SyntheticConfig:
    """How random scenes are drawn and how their truth and bags are written.

    Ranges are ``(low, high)``, drawn uniformly unless said otherwise.

    Attributes:
        lanes: number of lanes, inclusive range (2 to 4 lanes: 3 to 5 lane lines).
        lane_width_m: lane width (Portuguese urban roads and motorways are 3.0 to 3.75 m).
        oncoming_probability: chance that the lanes left of the ego direction carry oncoming traffic
            (a two-way road: a solid line between the directions).
        speed_mps: ego speed over a drive (constant within one drive).
        curvature_max: largest road curvature, 1/m (1/150 m is a tight urban bend at speed).
        straight_probability: chance that a 100 m stretch of the drive is straight.
        segment_m: length of the stretches a drive's road and roadside are drawn in (a stretch is
            generated from the seed and its number alone, so frame ``i`` does not depend on the
            drive's length).
        hfov_deg: horizontal field of view of the camera.
        aspect: width/height of the sensor; the vertical field of view follows from it, so a scene drawn
            at 512x256 is the 16:9 view squashed, exactly as a resized 1280x720 frame is.
        camera_height_m: height of the camera over the road (ATLASCAR2's cameras are on the roof).
        pitch_deg: camera pitch down, before jitter.
        jitter_pitch_deg, jitter_roll_deg: standard deviation of the camera's pitch and roll noise
            (road bumps, suspension), smooth over a drive plus a little per frame.
        vehicles_per_100m: mean vehicles per lane per 100 m.
        trees_per_100m, buildings_probability, poles_spacing_m: roadside density.
        shadow_probability: chance of a sunny scene (sharp shadows); otherwise overcast.
        exposure: range of the global exposure gain; a drive drifts within it.
        noise_sigma: sensor noise, in grey levels.
        blur_sigma_px_720: optical blur in pixels at 720 rows (scaled with the height).
        truth_line_px_720: thickness of lane-line truth at 720 rows, scaled with the image height (TuSimple's
            LaneNet masks are drawn 5 px thick at 1280x720).
        truth_range_m: lane-line truth stops this far ahead (TuSimple labels stop short of the horizon).
        min_visible_samples: a lane line is in the truth only if at least this many of its TuSimple rows
            are visible (inside the image, not occluded, within range); otherwise it is left out of
            both the instance map and the polylines, so the two always agree.
        near_m: near clipping distance of the camera.
        fps: frame rate of a written drive (the Flea3 cameras of ATLASCAR2 run at 15 Hz).
        image_topic, frame_id: where a written drive puts its images (the camera info goes on the
            topic's ``camera_info`` sibling, as ROS camera drivers do).
        start_ns: header stamp of the first frame of a written drive.
        record_delay_ns: record (log) time after the header stamp.
    """

    lanes: tuple[int, int] = (2, 4)
    lane_width_m: tuple[float, float] = (3.2, 3.75)
    oncoming_probability: float = 0.4
    speed_mps: tuple[float, float] = (8.0, 20.0)
    curvature_max: float = 1.0 / 150.0
    straight_probability: float = 0.35
    segment_m: float = 100.0
    hfov_deg: tuple[float, float] = (58.0, 68.0)
    aspect: float = 16.0 / 9.0
    camera_height_m: tuple[float, float] = (1.45, 1.75)
    pitch_deg: tuple[float, float] = (1.0, 4.0)
    jitter_pitch_deg: float = 0.35
    jitter_roll_deg: float = 0.5
    vehicles_per_100m: float = 1.2
    trees_per_100m: float = 6.0
    buildings_probability: float = 0.6
    poles_spacing_m: tuple[float, float] = (25.0, 40.0)
    shadow_probability: float = 0.65
    exposure: tuple[float, float] = (0.75, 1.2)
    noise_sigma: float = 2.0
    blur_sigma_px_720: float = 0.7
    truth_line_px_720: float = 5.0
    truth_range_m: float = 80.0
    min_visible_samples: int = 2
    near_m: float = 0.3
    fps: float = 15.0
    image_topic: str = "/top_right_camera/image_raw"
    frame_id: str = "top_right_camera_optical_frame"
    start_ns: int = 1_600_000_000_000_000_000
    record_delay_ns: int = 3_000_000

    def __post_init__(self) -> None:
        if not 1 <= self.lanes[0] <= self.lanes[1] <= 8:
            raise SyntheticError(f"lanes must be a range within 1..8, got {self.lanes}")
        for name in ("lane_width_m", "speed_mps", "hfov_deg", "camera_height_m", "pitch_deg", "exposure"):
            low, high = getattr(self, name)
            if not 0 < low <= high:
                raise SyntheticError(f"{name} must be a positive range (low <= high), got {(low, high)}")
        if self.hfov_deg[1] >= 170:
            raise SyntheticError(f"hfov_deg must stay below 170 degrees, got {self.hfov_deg}")
        if not 0 < self.curvature_max <= 0.02:
            raise SyntheticError(f"curvature_max must be in (0, 0.02] 1/m, got {self.curvature_max}")
        if self.fps <= 0:
            raise SyntheticError(f"fps must be > 0, got {self.fps}")
        if self.truth_range_m <= self.near_m or self.near_m <= 0:
            raise SyntheticError("truth_range_m must be beyond near_m, and near_m > 0")
        if self.segment_m < 20:
            raise SyntheticError(f"segment_m must be >= 20 m, got {self.segment_m}")

    @property
    def period_ns(self) -> int:
        """Nanoseconds between frames of a written drive."""
        return round(1e9 / self.fps)

    def vfov_rad(self, hfov_deg: float) -> float:
        """Vertical field of view that goes with a horizontal one on this sensor."""
        return 2.0 * math.atan(math.tan(math.radians(hfov_deg) / 2.0) / self.aspect)


DEFAULT_CONFIG = SyntheticConfig()
