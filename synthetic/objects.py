"""Vertical things beside and on the road (vehicles, buildings, trees, poles) and their ground shadows.

Each object becomes a ``Drawable``: its distance (for the painter's order, far to near) and how to draw
it on a ``Canvas``. Objects are placed in road coordinates (``s`` ahead, offset from the centreline)
through ``synthetic.road``, the same geometry as the road itself.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from synthetic import classes
from synthetic.camera import View
from synthetic.canvas import Canvas
from synthetic.road import heading, point_at
from synthetic.scene import Building, Pole, Road, SceneParams, Tree, Vehicle

UP = np.array([0.0, 0.0, 1.0])
GLASS = (72.0, 58.0, 48.0)
UNDER = (28.0, 28.0, 30.0)
TAIL_LIGHT = (40.0, 40.0, 200.0)
HEAD_LIGHT = (215.0, 235.0, 240.0)
PLATE = (225.0, 228.0, 230.0)
TRUNK = (45.0, 60.0, 78.0)
CHUNK_M = 6.0
"""Facades are drawn in pieces this long, each in its own place in the painter's order."""
MIN_PARTS_PX = 5.0
"""Vehicles narrower than this (pixels) are drawn as one box."""
MIN_DETAILS_PX = 14.0
"""Vehicles narrower than this get no windows or lights; crowns under half of it no leaf blobs."""
MIN_WINDOW_PX = 1.5
"""Facades whose windows would be narrower than this are drawn plain."""
MAX_SHADOW_PER_M = 4.0
"""Longest shadow per metre of height (a low sun)."""


@dataclass(frozen=True)
class Drawable:
    """One thing to paint: its distance from the camera, a sphere that holds it, and how to draw it."""

    distance: float
    centre: np.ndarray
    radius: float
    draw: Callable[[Canvas], None]


# -- geometry helpers -----------------------------------------------------------------------------------


def _ground(road: Road, s: float, offset: float) -> np.ndarray:
    x, y = point_at(road, s, offset)
    return np.array([x, y, 0.0])


def _axes(road: Road, s: float, reverse: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Forward and right unit vectors of the road at ``s`` in the car frame (turned round if ``reverse``)."""
    psi = heading(road, s) + (math.pi if reverse else 0.0)
    return np.array([math.sin(psi), math.cos(psi), 0.0]), np.array([math.cos(psi), -math.sin(psi), 0.0])


class Box:
    """An oriented box: centre on the ground, forward and right axes, extents along them and up."""

    def __init__(
        self,
        centre: np.ndarray,
        fwd: np.ndarray,
        right: np.ndarray,
        a: tuple[float, float],
        b: tuple[float, float],
        z: tuple[float, float],
    ) -> None:
        self.centre, self.fwd, self.right = centre, fwd, right
        self.a, self.b, self.z = a, b, z

    def point(self, a: float, b: float, z: float) -> np.ndarray:
        return self.centre + a * self.right + b * self.fwd + z * UP

    def faces(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Each face's outward normal and corners (bottom-left, bottom-right, top-right, top-left)."""
        (a0, a1), (b0, b1), (z0, z1) = self.a, self.b, self.z
        p = self.point
        return {
            "rear": (-self.fwd, np.array([p(a1, b0, z0), p(a0, b0, z0), p(a0, b0, z1), p(a1, b0, z1)])),
            "front": (self.fwd, np.array([p(a0, b1, z0), p(a1, b1, z0), p(a1, b1, z1), p(a0, b1, z1)])),
            "left": (-self.right, np.array([p(a0, b0, z0), p(a0, b1, z0), p(a0, b1, z1), p(a0, b0, z1)])),
            "right": (self.right, np.array([p(a1, b1, z0), p(a1, b0, z0), p(a1, b0, z1), p(a1, b1, z1)])),
            "top": (UP, np.array([p(a0, b0, z1), p(a1, b0, z1), p(a1, b1, z1), p(a0, b1, z1)])),
        }

    def footprint(self) -> np.ndarray:
        (a0, a1), (b0, b1) = self.a, self.b
        return np.array([self.point(a, b, 0.0)[:2] for a, b in ((a0, b0), (a1, b0), (a1, b1), (a0, b1))])


def _visible(normal: np.ndarray, quad: np.ndarray, camera: np.ndarray) -> bool:
    return float(np.dot(normal, camera - quad.mean(axis=0))) > 0.0


def sub_quad(quad: np.ndarray, u0: float, u1: float, w0: float, w1: float) -> np.ndarray:
    """The part ``[u0, u1] x [w0, w1]`` (fractions across and up) of a face's quad."""
    origin, across, up = quad[0], quad[1] - quad[0], quad[3] - quad[0]
    return np.array([origin + u * across + w * up for u, w in ((u0, w0), (u1, w0), (u1, w1), (u0, w1))])


def _draw_box(canvas: Canvas, box: Box, colour, cls: int, distance: float, camera: np.ndarray):
    """Fill a box's visible faces; returns them by name (normal, quad) for details on top."""
    shown = {}
    for name, (normal, quad) in box.faces().items():
        if _visible(normal, quad, camera) and canvas.fill(quad, canvas.shade(colour, normal, distance), cls):
            shown[name] = (normal, quad)
    return shown


# -- vehicles -----------------------------------------------------------------------------------------


def vehicle_boxes(params: SceneParams, v: Vehicle) -> tuple[list[tuple[str, Box]], Box]:
    """The parts of a vehicle (name, box) in drawing order, and its whole outline box."""
    road = params.road
    centre = _ground(road, v.s_m, v.offset_m)
    fwd, right = _axes(road, v.s_m, v.oncoming)
    hl, hw, h = v.length_m / 2, v.width_m / 2, v.height_m

    def box(a, b, z):
        return Box(centre, fwd, right, a, b, z)

    outline = box((-hw, hw), (-hl, hl), (0.0, h))
    if v.kind == "car":
        belt = 0.3 + 0.5 * (h - 0.3)
        parts = [
            ("under", box((-0.95 * hw, 0.95 * hw), (-0.93 * hl, 0.93 * hl), (0.0, 0.32))),
            ("body", box((-hw, hw), (-hl, hl), (0.3, belt))),
            ("cabin", box((-0.88 * hw, 0.88 * hw), (-hl + 0.36 * hl, hl - 0.62 * hl), (belt, h))),
        ]
    elif v.kind == "truck":
        cab = min(2.3, 0.3 * v.length_m)
        parts = [
            ("under", box((-0.95 * hw, 0.95 * hw), (-0.97 * hl, 0.97 * hl), (0.0, 0.6))),
            ("cargo", box((-hw, hw), (-hl, hl - cab - 0.2), (0.55, h))),
            ("cab", box((-hw, hw), (hl - cab, hl), (0.55, 0.8 * h))),
        ]
    else:
        parts = [
            ("under", box((-0.95 * hw, 0.95 * hw), (-0.97 * hl, 0.97 * hl), (0.0, 0.4))),
            ("bus", box((-hw, hw), (-hl, hl), (0.35, h))),
        ]
    return parts, outline


def _draw_vehicle(canvas: Canvas, params: SceneParams, v: Vehicle, distance: float) -> None:
    camera = np.array([0.0, 0.0, params.camera.height_m])
    cls = classes.VEHICLE_CLASSES[v.kind]
    parts, outline = vehicle_boxes(params, v)
    size_px = canvas.view.fx * v.width_m / max(distance, 1.0)
    if size_px < MIN_PARTS_PX:  # a few pixels: one box is all that shows
        _draw_box(canvas, outline, v.colour, cls, distance, camera)
        return
    details = size_px >= MIN_DETAILS_PX
    for name, box in parts:
        colour = UNDER if name == "under" else v.colour
        shown = _draw_box(canvas, box, colour, cls, distance, camera)
        if name == "cabin" and details:
            for face in ("rear", "front", "left", "right"):
                if face in shown:
                    _, quad = shown[face]
                    glass = sub_quad(quad, 0.07, 0.93, 0.06, 0.88)
                    canvas.fill(glass, canvas.shade(GLASS, None, distance), None)
        if name in ("body", "cargo", "bus", "cab") and details:
            _vehicle_details(canvas, name, shown, v, distance)
        if name in ("body", "cargo", "bus") and details:
            _wheels(canvas, box, shown, v, distance)


def _vehicle_details(canvas: Canvas, part: str, shown: dict, v: Vehicle, distance: float) -> None:
    """Lights, plate, bumper and windows on the visible faces of a vehicle part."""
    for face, (normal, quad) in shown.items():
        if face == "top":
            continue
        details = []
        if face in ("rear", "front") and part in ("body", "cargo", "bus"):
            light = TAIL_LIGHT if face == "rear" else HEAD_LIGHT
            low = 0.02 if part == "cargo" else (0.1 if part == "bus" else 0.55)
            high = low + (0.06 if part == "cargo" else 0.2)
            details += [
                (sub_quad(quad, 0.03, 0.2, low, high), light),
                (sub_quad(quad, 0.8, 0.97, low, high), light),
                (sub_quad(quad, 0.0, 1.0, 0.0, 0.12), tuple(0.55 * c for c in v.colour)),
            ]
            if part == "body":
                details.append((sub_quad(quad, 0.38, 0.62, 0.2, 0.42), PLATE))
            if part == "cargo":
                details.append((sub_quad(quad, 0.495, 0.505, 0.1, 0.98), tuple(0.6 * c for c in v.colour)))
        if part == "bus":
            high = 0.92 if face == "front" else 0.85
            low = 0.3 if face == "front" else 0.45
            details.append((sub_quad(quad, 0.04, 0.96, low, high), GLASS))
        if part == "cab" and face != "rear":
            details.append((sub_quad(quad, 0.06, 0.94, 0.5, 0.92), GLASS))
        for corners, colour in details:
            canvas.fill(corners, canvas.shade(colour, None if colour == GLASS else normal, distance), None)


def _wheels(canvas: Canvas, box: Box, shown: dict, v: Vehicle, distance: float) -> None:
    """Dark wheels on the visible sides, reaching below the body to the road."""
    radius = 0.31 if v.kind == "car" else 0.48
    half = v.length_m / 2
    axles = (-half + 0.85, half - 0.85) if v.kind == "car" else (-half + 1.4, -half + 2.6, half - 1.6)
    colour = canvas.shade(UNDER, None, distance)
    for face, a in (("left", box.a[0]), ("right", box.a[1])):
        if face not in shown:
            continue
        for b in axles:
            quad = np.array(
                [
                    box.point(a, b - radius, 0.0),
                    box.point(a, b + radius, 0.0),
                    box.point(a, b + radius, 2 * radius),
                    box.point(a, b - radius, 2 * radius),
                ]
            )
            canvas.fill(quad, colour, classes.VEHICLE_CLASSES[v.kind])


# -- roadside -----------------------------------------------------------------------------------------


def _billboard(base: np.ndarray, width: float, z0: float, z1: float) -> np.ndarray:
    """A vertical quad facing the camera, centred on a ground point."""
    flat = base[:2]
    norm = max(float(np.hypot(*flat)), 1e-6)
    side = np.array([flat[1], -flat[0], 0.0]) / norm * (width / 2)
    return np.array(
        [base - side + z0 * UP, base + side + z0 * UP, base + side + z1 * UP, base - side + z1 * UP]
    )


_CROWN_BLOBS = (
    (-0.38, 0.22, 0.62, 1.14),
    (0.42, 0.08, 0.58, 0.86),
    (0.05, -0.38, 0.55, 0.93),
    (-0.1, 0.45, 0.45, 1.2),
)
"""Sub-blobs of a crown: offset right and up (in radii), radius and brightness factors."""


def _draw_tree(canvas: Canvas, params: SceneParams, tree: Tree, distance: float) -> None:
    base = _ground(params.road, tree.s_m, tree.offset_m)
    trunk = _billboard(base, 0.3, 0.0, tree.trunk_m + 0.4 * tree.crown_m)
    canvas.fill(trunk, canvas.shade(TRUNK, None, distance), classes.VEGETATION)
    centre = base + (tree.trunk_m + 0.75 * tree.crown_m) * UP
    flat = base[:2] / max(float(np.hypot(*base[:2])), 1e-6)
    side = np.array([flat[1], -flat[0], 0.0])
    canvas.disc(centre, tree.crown_m, canvas.shade(tree.colour, None, distance), classes.VEGETATION)
    if canvas.view.fx * tree.crown_m / max(distance, 1.0) < MIN_DETAILS_PX / 2:
        return
    for du, dz, radius, bright in _CROWN_BLOBS:
        c = centre + tree.crown_m * (du * side + dz * UP)
        colour = tuple(bright * x for x in tree.colour)
        canvas.disc(c, radius * tree.crown_m, canvas.shade(colour, None, distance), classes.VEGETATION)


def _draw_pole(canvas: Canvas, params: SceneParams, pole: Pole, distance: float) -> None:
    base = _ground(params.road, pole.s_m, pole.offset_m)
    colour = canvas.shade(pole.colour, None, distance)
    canvas.fill(_billboard(base, 0.16, 0.0, pole.height_m), colour, classes.POLE)
    _, right = _axes(params.road, pole.s_m)
    toward = -math.copysign(1.0, pole.offset_m) * right
    top = base + pole.height_m * UP
    end = top + pole.arm_m * toward
    canvas.fill(np.array([top, end, end - 0.12 * UP, top - 0.12 * UP]), colour, classes.POLE)
    head = np.array([end - 0.5 * toward, end, end - 0.28 * UP, end - 0.5 * toward - 0.28 * UP])
    canvas.fill(head, canvas.shade((60.0, 60.0, 62.0), None, distance), classes.POLE)


def _building_chunks(b: Building) -> list[tuple[float, float]]:
    edges = [*np.arange(b.s0_m, b.s1_m, CHUNK_M), b.s1_m]
    return [(float(lo), float(hi)) for lo, hi in itertools.pairwise(edges) if hi - lo > 1e-3]


def _draw_facade(
    canvas: Canvas, params: SceneParams, b: Building, sa: float, sb: float, distance: float
) -> None:
    road = params.road
    pa, pb = _ground(road, sa, b.side * b.setback_m), _ground(road, sb, b.side * b.setback_m)
    _, right = _axes(road, (sa + sb) / 2)
    normal = -b.side * right
    quad = np.array([pa, pb, pb + b.height_m * UP, pa + b.height_m * UP])
    if not canvas.fill(quad, canvas.shade(b.colour, normal, distance), classes.BUILDING):
        return
    if canvas.view.fx * 1.2 / max(distance, 1.0) < MIN_WINDOW_PX:
        return
    cornice = sub_quad(quad, 0.0, 1.0, 1.0 - 0.35 / b.height_m, 1.0)
    canvas.fill(cornice, canvas.shade(tuple(0.8 * c for c in b.colour), normal, distance), None)
    canvas.fill_many(_windows(b, sa, sb, pa, pb), canvas.shade(b.window_colour, None, distance))


def _windows(b: Building, sa: float, sb: float, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """Window quads of the facade piece between ``sa`` and ``sb`` (straight between its ends)."""
    spacing = b.window_spacing_m
    first = b.s0_m + spacing / 2
    centres = [c for c in np.arange(first, b.s1_m - 0.8, spacing) if sa <= c < sb]
    if not centres:
        return np.zeros((0, 4, 3))
    rows = [(0.5, 2.5)] + [(z, z + 1.4) for z in np.arange(b.floor_m + 0.9, b.height_m - 1.2, b.floor_m)]
    quads = []
    for c in centres:
        for lo, hi in rows:
            f0 = (c - 0.6 - sa) / (sb - sa)
            f1 = (c + 0.6 - sa) / (sb - sa)
            p0, p1 = pa + f0 * (pb - pa), pa + f1 * (pb - pa)
            quads.append([p0 + lo * UP, p1 + lo * UP, p1 + hi * UP, p0 + hi * UP])
    return np.array(quads)


def _draw_end_wall(canvas: Canvas, params: SceneParams, b: Building, distance: float) -> None:
    road = params.road
    near = _ground(road, b.s0_m, b.side * b.setback_m)
    back = _ground(road, b.s0_m, b.side * (b.setback_m + 10.0))
    fwd, _ = _axes(road, b.s0_m)
    quad = np.array([near, back, back + b.height_m * UP, near + b.height_m * UP])
    canvas.fill(quad, canvas.shade(tuple(0.85 * c for c in b.colour), -fwd, distance), classes.BUILDING)


# -- all of them ----------------------------------------------------------------------------------------


def _distance(point: np.ndarray) -> float:
    return float(np.hypot(point[0], point[1]))


def drawables(params: SceneParams, view: View | None = None) -> list[Drawable]:
    """Everything standing in the scene, sorted far to near; with a ``view``, only what it can see."""
    road = params.road
    out: list[Drawable] = []

    def add(base: np.ndarray, height: float, radius: float, draw: Callable[[Canvas, float], None]) -> None:
        dist = _distance(base)
        out.append(Drawable(dist, base + height / 2 * UP, radius, lambda c: draw(c, dist)))

    for b in params.buildings:
        for sa, sb in _building_chunks(b):
            mid = _ground(road, (sa + sb) / 2, b.side * b.setback_m)
            reach = math.hypot(sb - sa, b.height_m) / 2 + 1.0
            add(mid, b.height_m, reach, lambda c, d, b=b, sa=sa, sb=sb: _draw_facade(c, params, b, sa, sb, d))
        if b.s0_m > 0:
            corner = _ground(road, b.s0_m, b.side * (b.setback_m + 5.0))
            add(
                corner,
                b.height_m,
                math.hypot(10.0, b.height_m) / 2 + 1.0,
                lambda c, d, b=b: _draw_end_wall(c, params, b, d),
            )
    for tree in params.trees:
        base = _ground(road, tree.s_m, tree.offset_m)
        top = tree.trunk_m + 2 * tree.crown_m
        add(base, top, top / 2 + tree.crown_m, lambda c, d, t=tree: _draw_tree(c, params, t, d))
    for pole in params.poles:
        base = _ground(road, pole.s_m, pole.offset_m)
        add(
            base,
            pole.height_m,
            pole.height_m / 2 + pole.arm_m,
            lambda c, d, p=pole: _draw_pole(c, params, p, d),
        )
    for v in params.vehicles:
        base = _ground(road, v.s_m, v.offset_m)
        reach = math.sqrt(v.length_m**2 + v.width_m**2 + v.height_m**2) / 2
        add(base, v.height_m, reach, lambda c, d, v=v: _draw_vehicle(c, params, v, d))
    if view is not None:
        out = [item for item in out if view.sees(item.centre, item.radius)]
    out.sort(key=lambda item: -item.distance)
    return out


def shadow_polygons(params: SceneParams) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Ground polygons (car-frame ``(N, 2)``) of sun shadows and of contact shadows under vehicles."""
    light, road = params.light, params.road
    contact = []
    sun: list[np.ndarray] = []
    for v in params.vehicles:
        _, outline = vehicle_boxes(params, v)
        foot = outline.footprint()
        mid = foot.mean(axis=0)
        contact.append(mid + 1.06 * (foot - mid))
    if light.shadow_strength <= 0:
        return sun, contact
    az, el = light.sun_azimuth_rad, light.sun_elevation_rad
    per_m = min(1.0 / math.tan(max(el, 1e-3)), MAX_SHADOW_PER_M)
    away = -np.array([math.sin(az), math.cos(az)])

    def cast(points: np.ndarray, height: float) -> np.ndarray:
        both = np.concatenate([points, points + away * height * per_m]).astype(np.float32)
        return cv2.convexHull(both)[:, 0, :].astype(np.float64)

    for v in params.vehicles:
        _, outline = vehicle_boxes(params, v)
        sun.append(cast(outline.footprint(), v.height_m))
    across = np.array([away[1], -away[0]])
    for tree in params.trees:
        base = _ground(road, tree.s_m, tree.offset_m)[:2]
        sun.append(cast(np.array([base - 0.15 * across, base + 0.15 * across]), tree.trunk_m))
        centre = base + away * (tree.trunk_m + 0.75 * tree.crown_m) * per_m
        stretch = min(1.0 / max(math.sin(el), 1e-3), 3.0)
        t = np.linspace(0, 2 * math.pi, 16, endpoint=False)[:, None]
        sun.append(centre + tree.crown_m * (np.cos(t) * across + np.sin(t) * stretch * away))
    for pole in params.poles:
        base = _ground(road, pole.s_m, pole.offset_m)[:2]
        sun.append(cast(np.array([base - 0.08 * across, base + 0.08 * across]), pole.height_m))
    for b in params.buildings:
        for sa, sb in _building_chunks(b):
            pa = _ground(road, sa, b.side * b.setback_m)[:2]
            pb = _ground(road, sb, b.side * b.setback_m)[:2]
            sun.append(cast(np.array([pa, pb]), b.height_m))
    return sun, contact
