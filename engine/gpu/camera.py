"""A perspective camera with look-at, orbit, pan, dolly, free-look and framing.

Right-handed, Y up by default, OpenGL clip space (z in [-1, 1]). Matrices are
(4, 4) float64 acting on column vectors, row-major in numpy; upload them with
``.T`` (or ``astype('f4').T.tobytes()``) since GLSL matrices are column-major.
No GL here: the viewer drives a camera from its controls without a context.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(4, 4) float64 view matrix looking from ``eye`` at ``target``."""
    eye, target, up = (np.asarray(a, np.float64) for a in (eye, target, up))
    f = _unit(target - eye)
    s = _unit(np.cross(f, up))
    if not np.any(s):  # looking along up: pick any perpendicular
        s = _unit(np.cross(f, np.array([1.0, 0.0, 0.0]) if abs(f[0]) < 0.9 else [0.0, 0.0, 1.0]))
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_y_degrees: float, aspect: float, near: float, far: float) -> np.ndarray:
    """(4, 4) float64 OpenGL perspective projection."""
    f = 1.0 / math.tan(math.radians(fov_y_degrees) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    axis = _unit(np.asarray(axis, np.float64))
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * np.dot(axis, v) * (1 - c)


@dataclass
class Camera:
    """Eye, target and up (world units), vertical field of view in degrees."""

    eye: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 5.0]))
    target: np.ndarray = field(default_factory=lambda: np.zeros(3))
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    fov_y: float = 45.0
    near: float = 0.01
    far: float = 1000.0

    def __post_init__(self) -> None:
        self.eye = np.asarray(self.eye, np.float64).copy()
        self.target = np.asarray(self.target, np.float64).copy()
        self.up = np.asarray(self.up, np.float64).copy()

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(self.eye - self.target))

    def view(self) -> np.ndarray:
        """(4, 4) float64 world -> eye."""
        return look_at(self.eye, self.target, self.up)

    def projection(self, aspect: float) -> np.ndarray:
        """(4, 4) float64 eye -> clip for a width / height ``aspect``."""
        return perspective(self.fov_y, aspect, self.near, self.far)

    def view_projection(self, aspect: float) -> np.ndarray:
        return self.projection(aspect) @ self.view()

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(right, up, forward) unit vectors of the view."""
        v = self.view()
        return v[0, :3].copy(), v[1, :3].copy(), -v[2, :3].copy()

    def look_at(self, eye, target, up=None) -> None:
        self.eye = np.asarray(eye, np.float64).copy()
        self.target = np.asarray(target, np.float64).copy()
        if up is not None:
            self.up = np.asarray(up, np.float64).copy()

    def orbit(self, yaw: float, pitch: float) -> None:
        """Turn the eye around the target: ``yaw`` about ``up``, ``pitch`` (radians)
        raising the eye towards ``up`` (negative: lowering it), stopping short of the poles."""
        offset = self.eye - self.target
        offset = _rotate(offset, self.up, yaw)
        # rotating about (offset x up) takes the offset towards up
        right = _unit(np.cross(offset, self.up))
        current = math.acos(np.clip(np.dot(_unit(offset), _unit(self.up)), -1.0, 1.0))
        limit = 1e-3
        pitch = float(np.clip(pitch, -(math.pi - limit - current), current - limit))
        self.eye = self.target + _rotate(offset, right, pitch)

    def look(self, yaw: float, pitch: float) -> None:
        """Free look: turn the target around the eye (radians)."""
        offset = self.target - self.eye
        offset = _rotate(offset, self.up, yaw)
        right = _unit(np.cross(offset, self.up))
        rotated = _rotate(offset, right, pitch)
        if abs(np.dot(_unit(rotated), _unit(self.up))) < 0.999:
            offset = rotated
        self.target = self.eye + offset

    def pan(self, dx: float, dy: float) -> None:
        """Move eye and target together in the view plane (world units)."""
        right, up, _ = self.basis()
        delta = right * dx + up * dy
        self.eye += delta
        self.target += delta

    def dolly(self, amount: float) -> None:
        """Move the eye towards the target by ``amount`` world units (not past it)."""
        _, _, forward = self.basis()
        step = min(amount, self.distance - 1e-6 * max(self.distance, 1.0))
        self.eye = self.eye + forward * step

    def look_from(self, eye, target, fov_y: float, lo, hi) -> None:
        """Look from ``eye`` at ``target`` with ``fov_y`` degrees (a scene file's
        ``[camera]``), near and far set from the distance and the box ``[lo, hi]``."""
        self.look_at(eye, target)
        self.fov_y = float(fov_y)
        radius = max(float(np.linalg.norm(np.asarray(hi) - np.asarray(lo))) / 2.0, 1e-6)
        dist = self.distance
        self.near = max(dist * 1e-3, 1e-4)
        self.far = dist + radius * 4.0

    def frame_bounds(self, lo, hi, *, direction=(0.35, 0.45, 1.0)) -> None:
        """Aim at the box ``[lo, hi]`` from ``direction`` so all of it is in view,
        and set near/far to suit its size."""
        lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        center = (lo + hi) / 2.0
        radius = max(float(np.linalg.norm(hi - lo)) / 2.0, 1e-6)
        dist = radius / math.sin(math.radians(self.fov_y) / 2.0) * 1.05
        self.target = center
        self.eye = center + _unit(np.asarray(direction, np.float64)) * dist
        self.near = max(dist - radius * 1.5, dist * 1e-3)
        self.far = dist + radius * 4.0
