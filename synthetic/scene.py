"""What one synthetic frame shows, as plain frozen records in metres, radians and BGR colours.

Nothing here depends on the image size: the same ``SceneParams`` rendered at 1280x720 and at 512x256
give the same scene. Positions along the road are ``s`` (metres ahead of the camera) and lateral
offsets from the road's centreline (metres, right positive), so objects follow the road's curve.
The car frame is X right, Y forward, Z up, with the camera above its origin.
"""

from __future__ import annotations

from dataclasses import dataclass, field

Colour = tuple[float, float, float]
"""A BGR colour, 0..255 floats."""

SOLID = "solid"
DASHED = "dashed"


@dataclass(frozen=True, slots=True)
class Camera:
    """A pinhole camera over flat ground: fields of view, mounting height and attitude."""

    hfov_rad: float
    vfov_rad: float
    height_m: float
    pitch_rad: float
    """Down positive."""
    roll_rad: float = 0.0
    """About the optical axis (camera jitter)."""
    yaw_rad: float = 0.0
    """Right positive, relative to the car's forward axis."""


@dataclass(frozen=True, slots=True)
class Road:
    """The road ahead: its centreline in the car frame, its lanes, markings and borders.

    The centreline is ``X = c0 + c1*Y + c2*Y**2 + c3*Y**3`` up to ``fit_range_m`` ahead and straight
    on beyond (a cubic fit of a clothoid, the usual lane model). Lane lines are numbered from the left
    edge: line ``k`` lies ``(k - lanes/2) * lane_width_m`` right of the centreline.
    """

    centre: tuple[float, float, float, float]
    lanes: int
    lane_width_m: float
    line_styles: tuple[str, ...]
    """``SOLID`` or ``DASHED`` for each of the ``lanes + 1`` lines, left to right."""
    line_width_m: tuple[float, ...]
    dash_m: float = 3.0
    gap_m: float = 6.0
    odometer_m: float = 0.0
    """Distance the car has driven; the dash phase and the ground textures move with it."""
    fit_range_m: float = 120.0
    shoulder_m: float = 0.4
    """Asphalt between the edge line's centre and the curb."""
    curb_m: float = 0.2
    sidewalk_m: tuple[float, float] = (2.5, 2.5)
    """Left and right sidewalk widths (beyond the curb)."""
    asphalt: Colour = (92.0, 90.0, 88.0)
    paint: Colour = (225.0, 228.0, 230.0)
    paint_wear: float = 0.1
    """0 fresh paint, 1 worn away; worn paint is patchy and less bright."""
    curb: Colour = (175.0, 178.0, 180.0)
    sidewalk: Colour = (160.0, 166.0, 170.0)
    terrain: Colour = (60.0, 110.0, 95.0)
    texture_seed: int = 0

    @property
    def half_width_m(self) -> float:
        """Centreline to curb: half the lanes plus the shoulder."""
        return self.lanes * self.lane_width_m / 2.0 + self.shoulder_m

    def line_offset_m(self, k: int) -> float:
        """Lateral offset of lane line ``k`` (0 = left edge) from the centreline."""
        return (k - self.lanes / 2.0) * self.lane_width_m


@dataclass(frozen=True, slots=True)
class Vehicle:
    """A car, truck or bus on the road: a few boxes with windows and lights."""

    s_m: float
    """Along the road, of the vehicle's centre."""
    offset_m: float
    """Lateral offset of its centre from the road centreline."""
    length_m: float = 4.4
    width_m: float = 1.8
    height_m: float = 1.5
    colour: Colour = (180.0, 180.0, 180.0)
    kind: str = "car"
    """``"car"``, ``"truck"`` or ``"bus"`` (Cityscapes classes 13, 14, 15)."""
    oncoming: bool = False


@dataclass(frozen=True, slots=True)
class Building:
    """A facade along one side of the road between ``s0_m`` and ``s1_m``, ``setback_m`` from the centre."""

    side: int
    """-1 left, +1 right."""
    s0_m: float
    s1_m: float
    setback_m: float
    height_m: float
    colour: Colour
    window_colour: Colour = (70.0, 60.0, 55.0)
    floor_m: float = 3.0
    window_spacing_m: float = 3.5


@dataclass(frozen=True, slots=True)
class Tree:
    """A trunk and a round crown beside the road."""

    s_m: float
    offset_m: float
    trunk_m: float = 2.5
    crown_m: float = 2.0
    """Crown radius."""
    colour: Colour = (50.0, 105.0, 70.0)


@dataclass(frozen=True, slots=True)
class Pole:
    """A street light: a post and an arm reaching over the road."""

    s_m: float
    offset_m: float
    height_m: float = 7.0
    arm_m: float = 1.5
    colour: Colour = (120.0, 125.0, 128.0)


@dataclass(frozen=True, slots=True)
class Light:
    """Illumination, atmosphere and sensor: sun and shadows, sky, haze, exposure, blur and noise."""

    exposure: float = 1.0
    white_balance: Colour = (1.0, 1.0, 1.0)
    sun_azimuth_rad: float = 0.8
    """Relative to the car's heading, clockwise."""
    sun_elevation_rad: float = 0.7
    shadow_strength: float = 0.5
    """How much sunlight shadows take away, 0 (overcast) to 1."""
    sky_zenith: Colour = (190.0, 130.0, 80.0)
    sky_horizon: Colour = (235.0, 215.0, 195.0)
    cloudiness: float = 0.3
    haze_m: float = 600.0
    """Distance at which 63 % of a colour is lost to the horizon's."""
    skyline: Colour = (120.0, 130.0, 115.0)
    skyline_height_rad: float = 0.03
    heading_rad: float = 0.0
    """The car's heading in the world: the skyline and clouds turn with it."""
    noise_sigma: float = 2.0
    blur_sigma_px_720: float = 0.7
    seed: int = 0
    """Seed of the sky's textures (clouds, skyline): fixed over a drive."""
    noise_seed: int = 0
    """Seed of the sensor noise: new every frame."""


@dataclass(frozen=True, slots=True)
class SceneParams:
    """Everything one synthetic frame shows; ``render_frame(params, size)`` draws it at any size."""

    camera: Camera
    road: Road
    light: Light = field(default_factory=Light)
    vehicles: tuple[Vehicle, ...] = ()
    buildings: tuple[Building, ...] = ()
    trees: tuple[Tree, ...] = ()
    poles: tuple[Pole, ...] = ()
