"""The pinhole camera of a scene at one image size: intrinsics, attitude, projection and pixel rays.

Car frame: X right, Y forward, Z up; the camera sits at ``(0, 0, height)``. Camera (optical) frame:
x right, y down, z forward, as in ROS's ``*_optical_frame`` and OpenCV. Pixel centres are at integer
coordinates, so the principal point of a ``W x H`` image is ``((W - 1) / 2, (H - 1) / 2)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from synthetic.scene import Camera


def intrinsics(camera: Camera, size: tuple[int, int]) -> np.ndarray:
    """The 3x3 camera matrix ``K`` for an image of ``size`` (width, height).

    Focal lengths come from the two fields of view, so an image of any size shows the same view
    (with non-square pixels where the size's aspect differs from the sensor's).
    """
    width, height = size
    fx = (width / 2.0) / math.tan(camera.hfov_rad / 2.0)
    fy = (height / 2.0) / math.tan(camera.vfov_rad / 2.0)
    return np.array([[fx, 0.0, (width - 1) / 2.0], [0.0, fy, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def rotation(camera: Camera) -> np.ndarray:
    """Rows: the camera's x (right), y (down) and z (forward) axes in the car frame."""
    cy, sy = math.cos(camera.yaw_rad), math.sin(camera.yaw_rad)
    cp, sp = math.cos(camera.pitch_rad), math.sin(camera.pitch_rad)
    forward = np.array([sy * cp, cy * cp, -sp])
    right0 = np.array([cy, -sy, 0.0])
    down0 = np.cross(forward, right0)
    cr, sr = math.cos(camera.roll_rad), math.sin(camera.roll_rad)
    right = right0 * cr + down0 * sr
    down = down0 * cr - right0 * sr
    return np.stack([right, down, forward])


@dataclass(frozen=True)
class View:
    """A camera at one image size: ``K``, rotation ``R`` (car to camera), height and near plane."""

    K: np.ndarray
    R: np.ndarray
    height_m: float
    size: tuple[int, int]
    near_m: float = 0.3

    def __post_init__(self) -> None:
        object.__setattr__(self, "_origin", np.array([0.0, 0.0, self.height_m]))

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """Car-frame points ``(..., 3)`` in the camera frame."""
        return (points - self._origin) @ self.R.T

    def pixels(self, cam: np.ndarray) -> np.ndarray:
        """Camera-frame points ``(..., 3)`` with ``z > 0`` as pixel coordinates ``(..., 2)``."""
        z = cam[..., 2:3]
        return cam[..., :2] / z * np.array([self.fx, self.fy]) + self.K[:2, 2]

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Car-frame points as pixel coordinates and their depth (camera z); depth <= 0 is behind."""
        cam = self.to_camera(points)
        z = cam[..., 2]
        safe = np.where(z[..., None] > 1e-9, cam, np.nan)
        return self.pixels(safe), z

    def polygon(self, points: np.ndarray) -> np.ndarray | None:
        """A car-frame polygon clipped at the near plane, as pixel coordinates; ``None`` if all behind."""
        cam = clip_near(self.to_camera(points), self.near_m)
        if len(cam) < 3:
            return None
        return self.pixels(cam)

    def sees(self, centre: np.ndarray, radius: float) -> bool:
        """Whether a sphere (car frame) may show in the image: in front of the near plane and the frustum."""
        x, y, z = self.to_camera(centre)
        if z + radius < self.near_m:
            return False
        width, height = self.size
        slack = radius * 1.5
        tan_x = max(self.K[0, 2], width - 1 - self.K[0, 2]) / self.fx
        tan_y = max(self.K[1, 2], height - 1 - self.K[1, 2]) / self.fy
        return abs(x) - slack <= max(z, 0.0) * tan_x and abs(y) - slack <= max(z, 0.0) * tan_y

    def horizon_row(self, u: float) -> float:
        """Image row of the horizon at column ``u`` (where rays run parallel to the ground)."""
        fx, fy = self.fx, self.fy
        cx, cy = self.K[0, 2], self.K[1, 2]
        rz = self.R[:, 2]  # Z component of each camera axis
        # ray (xn, yn, 1) has Z = rz[0]*xn + rz[1]*yn + rz[2] = 0
        xn = (u - cx) / fx
        return float(cy + fy * (-(rz[0] * xn + rz[2]) / rz[1]))


def make_view(camera: Camera, size: tuple[int, int], near_m: float = 0.3) -> View:
    """The ``View`` of a scene's camera at an image size."""
    return View(intrinsics(camera, size), rotation(camera), camera.height_m, size, near_m)


def clip_near(cam: np.ndarray, near: float) -> np.ndarray:
    """A camera-frame polygon ``(N, 3)`` cut to the half-space ``z >= near`` (Sutherland-Hodgman)."""
    z = cam[:, 2]
    if z.min() >= near:
        return cam
    if z.max() < near:
        return cam[:0]
    out = []
    count = len(cam)
    for i in range(count):
        a, b = cam[i], cam[(i + 1) % count]
        a_in, b_in = a[2] >= near, b[2] >= near
        if a_in:
            out.append(a)
        if a_in != b_in:
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out)


@lru_cache(maxsize=8)
def _normalised_grid(size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    width, height = size
    u = np.arange(width, dtype=np.float32)
    v = np.arange(height, dtype=np.float32)
    u.setflags(write=False)
    v.setflags(write=False)
    return u, v


def pixel_rays(view: View, rows: slice | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Car-frame direction ``(dx, dy, dz)`` of the ray through every pixel (of ``rows``), float32.

    Each ray has camera-frame z = 1, so ``t * ray`` is a point at depth ``t``.
    """
    u, v = _normalised_grid(view.size)
    if rows is not None:
        v = v[rows]
    xn = (u - np.float32(view.K[0, 2])) / np.float32(view.fx)
    yn = (v - np.float32(view.K[1, 2])) / np.float32(view.fy)
    r = view.R.astype(np.float32)
    # direction in car frame = R^T (xn, yn, 1) = xn * R[0] + yn * R[1] + R[2]
    dirs = []
    for axis in range(3):
        dirs.append(xn[None, :] * r[0, axis] + yn[:, None] * r[1, axis] + r[2, axis])
    return dirs[0], dirs[1], dirs[2]
