"""Poses, trajectories and small planar geometry functions (core layer).

Frames: world x east, y north, z up; yaw counter-clockwise from +x, rad.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from encomp.errors import InputError

__all__ = ["Pose2", "Trajectory", "wrap_angle", "rotation_2d", "path_length", "densify_polyline", "densify_kernel"]


def wrap_angle(a):
    """Wrap angles (rad, scalar or array) into ``[-pi, pi)``."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi if not np.isscalar(a) else (a + math.pi) % (2.0 * math.pi) - math.pi


def rotation_2d(yaw_rad: float) -> np.ndarray:
    """2x2 rotation matrix taking robot-frame vectors to the world frame."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s], [s, c]])


def path_length(xy_m: np.ndarray) -> float:
    """Polyline length of ``(N, 2)`` points, m."""
    xy = np.asarray(xy_m, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] < 2:
        raise InputError(f"xy_m must have shape (N, 2), got {xy.shape}")
    if len(xy) < 2:
        return 0.0
    return float(np.sum(np.hypot(np.diff(xy[:, 0]), np.diff(xy[:, 1]))))


@dataclass(frozen=True)
class Pose2:
    """Planar pose in the world frame: position (m) and heading (rad)."""

    x_m: float
    y_m: float
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m", "yaw_rad"):
            v = getattr(self, name)
            try:
                f = float(v)
            except (TypeError, ValueError):
                raise InputError(f"Pose2.{name} must be a number, got {v!r}") from None
            if not math.isfinite(f):
                raise InputError(f"Pose2.{name} must be finite, got {v!r}")
            object.__setattr__(self, name, f)

    @classmethod
    def from_array(cls, a) -> "Pose2":
        """``(x, y[, yaw])`` (m, m, rad) as a pose; anything else is an :class:`InputError`."""
        try:
            a = np.asarray(a, dtype=np.float64).ravel()
        except (TypeError, ValueError):
            raise InputError(f"pose array must be numeric (x, y[, yaw]), got {type(a).__name__}") from None
        if a.shape not in ((2,), (3,)):
            raise InputError(f"pose array must have 2 or 3 entries (x, y[, yaw]), got shape {a.shape}")
        return cls(a[0], a[1], a[2] if len(a) == 3 else 0.0)

    def as_array(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.yaw_rad])

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m])

    def compose(self, other: "Pose2") -> "Pose2":
        """``self ⊕ other``: ``other`` expressed in this pose's frame, returned in the world."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return Pose2(self.x_m + c * other.x_m - s * other.y_m,
                     self.y_m + s * other.x_m + c * other.y_m,
                     wrap_angle(self.yaw_rad + other.yaw_rad))

    def inverse(self) -> "Pose2":
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return Pose2(-c * self.x_m - s * self.y_m, s * self.x_m - c * self.y_m, wrap_angle(-self.yaw_rad))

    def between(self, other: "Pose2") -> "Pose2":
        """Relative pose ``self⁻¹ ⊕ other`` (odometry increment)."""
        return self.inverse().compose(other)

    def transform_points(self, pts_body: np.ndarray) -> np.ndarray:
        """Body-frame points ``(N, 2|3)`` to world frame (z unchanged)."""
        p = np.asarray(pts_body, dtype=np.float64)
        out = p.copy()
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        out[:, 0] = self.x_m + c * p[:, 0] - s * p[:, 1]
        out[:, 1] = self.y_m + s * p[:, 0] + c * p[:, 1]
        return out


@dataclass(frozen=True)
class Trajectory:
    """A timed sequence of poses and the commands applied.

    Attributes:
        t_s: ``(N,)`` strictly increasing times, s.
        poses: ``(N, 3)`` x (m), y (m), yaw (rad) in the world frame.
        commands: ``(N, 2)`` commanded v (m/s), ω (rad/s) applied from ``t_s[k]``.
    """

    t_s: np.ndarray
    poses: np.ndarray
    commands: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=np.float64)
        p = np.asarray(self.poses, dtype=np.float64)
        c = np.asarray(self.commands, dtype=np.float64)
        if t.ndim != 1:
            raise InputError(f"Trajectory.t_s must be 1-D, got shape {t.shape}")
        n = len(t)
        if p.shape != (n, 3):
            raise InputError(f"Trajectory.poses must have shape ({n}, 3), got {p.shape}")
        if c.shape != (n, 2):
            raise InputError(f"Trajectory.commands must have shape ({n}, 2), got {c.shape}")
        for name, a in (("t_s", t), ("poses", p), ("commands", c)):
            if not np.all(np.isfinite(a)):
                raise InputError(f"Trajectory.{name} contains NaN or infinite values")
        if n > 1 and not np.all(np.diff(t) > 0):
            k = int(np.argmin(np.diff(t)))
            raise InputError(f"Trajectory.t_s must be strictly increasing; t_s[{k}]={t[k]} >= t_s[{k+1}]={t[k+1]}")
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "poses", p)
        object.__setattr__(self, "commands", c)

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if len(self) else 0.0

    @property
    def length_m(self) -> float:
        return path_length(self.poses[:, :2]) if len(self) else 0.0

    def pose(self, k: int) -> Pose2:
        return Pose2.from_array(self.poses[k])

    @classmethod
    def empty(cls) -> "Trajectory":
        return cls(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 2)))


@nb.njit(cache=True)
def densify_kernel(pts, spacing):
    """The kernel of :func:`densify_polyline` (numba; no checks): ``pts`` a C-contiguous
    float64 ``(N, 2)`` array with N >= 1, ``spacing`` > 0 (m)."""
    total = 0
    for k in range(pts.shape[0] - 1):
        L = math.hypot(pts[k + 1, 0] - pts[k, 0], pts[k + 1, 1] - pts[k, 1])
        total += max(1, int(math.ceil(L / spacing)))
    out = np.empty((total + 1, 2))
    c = 0
    for k in range(pts.shape[0] - 1):
        L = math.hypot(pts[k + 1, 0] - pts[k, 0], pts[k + 1, 1] - pts[k, 1])
        m = max(1, int(math.ceil(L / spacing)))
        for s in range(m):
            t = s / m
            out[c, 0] = pts[k, 0] + t * (pts[k + 1, 0] - pts[k, 0])
            out[c, 1] = pts[k, 1] + t * (pts[k + 1, 1] - pts[k, 1])
            c += 1
    out[c, 0] = pts[-1, 0]
    out[c, 1] = pts[-1, 1]
    return out


def densify_polyline(xy_m, max_step_m: float) -> np.ndarray:
    """``(M, 2)`` the polyline ``xy_m`` ``(N, 2)`` with every segment cut into equal steps of at
    most ``max_step_m`` (m); every vertex is kept, the first and last exactly.

    Raises:
        InputError: ``xy_m`` not a finite ``(N, 2)`` array with N >= 1, or ``max_step_m`` <= 0.
    """
    a = np.ascontiguousarray(xy_m, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2 or len(a) < 1 or not np.all(np.isfinite(a)):
        raise InputError(f"xy_m must be a finite (N, 2) polyline with N >= 1, got shape {a.shape}")
    if not (max_step_m > 0 and math.isfinite(max_step_m)):
        raise InputError(f"max_step_m must be finite and > 0, got {max_step_m!r}")
    return densify_kernel(a, float(max_step_m))
