"""Robot-centric observations, unicycle arcs and the action a path implies (layer 3).

Frames: the robot frame has +x forward, +y left, origin at the robot. A crop is
``(C, n, n)`` indexed ``[c, u, w]`` with ``u`` along robot +x and ``w`` along
robot +y (the same ``[i, j]`` convention as :mod:`encomp.grid`, rotated into the
heading); the robot sits at the crop centre.

A :class:`Rigid2` transform ``A`` is used by augmentation: an augmented
observation sees the world maps moved by ``A``, i.e. the value at world point
``x`` is read from the map at ``A⁻¹ x``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from encomp.errors import InputError
from encomp.geometry import Pose2, wrap_angle
from encomp.maps import MultiMap

from learned.spec import ActionSpace, ObservationSpec

__all__ = [
    "Rigid2", "Action", "crop_offsets_m", "robot_centric_crop", "goal_vector", "goal_channel",
    "arc_points", "action_from_poses", "action_from_path", "local_ground_m", "DEFAULT_LAYER_MAP",
]

#: Observation channel -> MultiMap layer(s) to read it from, first present wins.
DEFAULT_LAYER_MAP: dict[str, tuple[str, ...]] = {
    "cover": ("cover",),
    "threat": ("tau", "threat", "belief", "phi"),  # phi only when a pipeline keeps no tau
    "height": ("height",),
}


@dataclass(frozen=True)
class Rigid2:
    """Planar rigid transform ``x ↦ R(θ) x + t`` (world frame, m / rad)."""

    theta_rad: float = 0.0
    tx_m: float = 0.0
    ty_m: float = 0.0

    @classmethod
    def about(cls, theta_rad: float, center_xy: np.ndarray, shift_xy: np.ndarray) -> "Rigid2":
        """Rotation by ``theta_rad`` about ``center_xy`` followed by a shift ``shift_xy``."""
        c, s = math.cos(theta_rad), math.sin(theta_rad)
        cx, cy = float(center_xy[0]), float(center_xy[1])
        tx = cx - (c * cx - s * cy) + float(shift_xy[0])
        ty = cy - (s * cx + c * cy) + float(shift_xy[1])
        return cls(theta_rad, tx, ty)

    def inverse_apply(self, xy: np.ndarray) -> np.ndarray:
        """``A⁻¹ x`` for points ``(..., 2)``."""
        p = np.asarray(xy, dtype=np.float64)
        c, s = math.cos(self.theta_rad), math.sin(self.theta_rad)
        dx, dy = p[..., 0] - self.tx_m, p[..., 1] - self.ty_m
        return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)

    @property
    def is_identity(self) -> bool:
        return self.theta_rad == 0.0 and self.tx_m == 0.0 and self.ty_m == 0.0


IDENTITY = Rigid2()


@dataclass(frozen=True)
class Action:
    """A (v, ω) command: linear speed m/s, yaw rate rad/s (CCW positive). Unpacks as a pair."""

    v_mps: float
    omega_radps: float

    def __iter__(self):
        return iter((self.v_mps, self.omega_radps))

    def as_array(self) -> np.ndarray:
        return np.array([self.v_mps, self.omega_radps], dtype=np.float64)


def crop_offsets_m(spec: ObservationSpec) -> np.ndarray:
    """``(n, n, 2)`` robot-frame (x, y) of the crop cell centres, m."""
    n, r = spec.crop_cells, spec.crop_resolution_m
    c = (np.arange(n) + 0.5 - 0.5 * n) * r
    u, w = np.meshgrid(c, c, indexing="ij")
    return np.stack([u, w], axis=-1)


def _world_points(pose: Pose2, offsets: np.ndarray) -> np.ndarray:
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    x = pose.x_m + c * offsets[..., 0] - s * offsets[..., 1]
    y = pose.y_m + s * offsets[..., 0] + c * offsets[..., 1]
    return np.stack([x, y], axis=-1)


def resolve_layer(mm: MultiMap, channel: str, layer_map: dict[str, tuple[str, ...]] | None = None) -> str:
    names = (layer_map or DEFAULT_LAYER_MAP).get(channel, (channel,))
    for name in names:
        if name in mm:
            return name
    raise InputError(f"maps: observation channel '{channel}' needs one of layers {list(names)}, "
                     f"map has {sorted(mm.layers)}")


def local_ground_m(mm: MultiMap, xy: np.ndarray, radius_m: float = 6.0, transform: Rigid2 = IDENTITY) -> float:
    """Ground height near ``xy``: 10th percentile of observed heights within ``radius_m`` (0 if none)."""
    g = mm.grid
    r = max(radius_m, g.resolution_m)
    k = np.arange(-r, r + 1e-9, g.resolution_m)
    ox, oy = np.meshgrid(k, k, indexing="ij")
    m = ox ** 2 + oy ** 2 <= r * r
    pts = np.stack([ox[m] + xy[0], oy[m] + xy[1]], axis=-1)
    if not transform.is_identity:
        pts = transform.inverse_apply(pts)
    h = mm.sample("height", pts) if "height" in mm else np.array([np.nan])
    h = h[np.isfinite(h)]
    return float(np.percentile(h, 10)) if h.size else 0.0


def robot_centric_crop(mm: MultiMap, pose: Pose2, spec: ObservationSpec,
                       layer_map: dict[str, tuple[str, ...]] | None = None,
                       transform: Rigid2 = IDENTITY) -> np.ndarray:
    """Crop of the map stack around ``pose``, rotated into its heading.

    Args:
        mm: world-frame maps; needs the layers named by ``layer_map`` for every
            channel of ``spec.map_channels`` (defaults: cover; tau|threat|belief; height).
        pose: robot pose in the world frame.
        spec: crop size, resolution, channels.
        transform: augmentation; maps are read at ``A⁻¹ x``.
    Returns:
        ``(len(spec.map_channels), n, n)`` float32; unobserved (NaN) cells and
        cells outside the map read 0; height is metres above :func:`local_ground_m`,
        clipped to ``[0, spec.height_clip_m]``.
    """
    pts = _world_points(pose, crop_offsets_m(spec))
    if not transform.is_identity:
        pts = transform.inverse_apply(pts)
    out = np.zeros((len(spec.map_channels),) + pts.shape[:2], dtype=np.float32)
    for k, ch in enumerate(spec.map_channels):
        name = resolve_layer(mm, ch, layer_map)
        vals = mm.sample(name, pts)
        if ch == "height":
            ground = local_ground_m(mm, pose.xy, transform=transform)
            vals = np.clip(vals - ground, 0.0, spec.height_clip_m)
        out[k] = np.nan_to_num(vals, nan=0.0, posinf=0.0, neginf=0.0)
    return out


def goal_vector(pose: Pose2, goal_xy) -> np.ndarray:
    """Goal in the robot frame, ``(2,)`` m."""
    g = np.asarray(goal_xy, dtype=np.float64).ravel()
    if g.shape != (2,) or not np.all(np.isfinite(g)):
        raise InputError(f"goal_xy must be two finite numbers, got {goal_xy!r}")
    dx, dy = g[0] - pose.x_m, g[1] - pose.y_m
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    return np.array([c * dx + s * dy, -s * dx + c * dy])


def goal_channel(goal_r: np.ndarray, spec: ObservationSpec) -> np.ndarray:
    """The paper's goal map on the crop: distance to the goal per cell normalized by its maximum."""
    off = crop_offsets_m(spec)
    d = np.hypot(off[..., 0] - goal_r[0], off[..., 1] - goal_r[1])
    return (d / max(d.max(), 1e-9)).astype(np.float32)


def arc_points(pose: Pose2, v_mps: float, omega_radps: float, dt_s: float, step_m: float) -> np.ndarray:
    """Points ``(K, 2)`` (world, m) along the unicycle arc of ``(v, ω)`` for ``dt_s``, start included."""
    length = abs(v_mps) * dt_s
    k = max(2, int(math.ceil(length / max(step_m, 1e-6))) + 1)
    t = np.linspace(0.0, dt_s, k)
    th = pose.yaw_rad + omega_radps * t
    if abs(omega_radps) < 1e-6:
        x = pose.x_m + v_mps * t * math.cos(pose.yaw_rad)
        y = pose.y_m + v_mps * t * math.sin(pose.yaw_rad)
    else:
        r = v_mps / omega_radps
        x = pose.x_m + r * (np.sin(th) - math.sin(pose.yaw_rad))
        y = pose.y_m - r * (np.cos(th) - math.cos(pose.yaw_rad))
    return np.stack([x, y], axis=-1)


def action_from_poses(p0: Pose2, p1: Pose2, dt_s: float) -> Action:
    """The constant (v, ω) whose unicycle arc takes ``p0`` to ``p1`` in ``dt_s`` (odometry → action).

    ω is the heading change over ``dt_s``; v follows from the chord length
    ``ℓ = 2 (v/ω) sin(ω dt / 2)``, signed by whether the chord points forward.
    """
    if not dt_s > 0:
        raise InputError(f"dt_s must be > 0, got {dt_s!r}")
    rel = p0.between(p1)
    dth = float(wrap_angle(rel.yaw_rad))
    chord = math.hypot(rel.x_m, rel.y_m)
    sign = 1.0 if rel.x_m >= 0 else -1.0
    half = 0.5 * dth
    factor = 1.0 if abs(half) < 1e-6 else half / math.sin(half)
    return Action(sign * chord * factor / dt_s, dth / dt_s)


def action_from_path(path_xy, pose: Pose2, speed_mps: float = 1.0, dt_s: float = 1.0,
                     action_space: ActionSpace | None = None, min_lookahead_m: float = 0.5) -> Action:
    """The (v, ω) command a candidate path implies for the next decision period.

    Pure pursuit: the look-ahead point lies ``max(speed·dt, min_lookahead_m)``
    along the path from the path point nearest the robot; the arc through the
    robot (tangent to its heading) and that point has curvature
    ``κ = 2 y / (x² + y²)`` in the robot frame. ``v = speed_mps``, ``ω = v κ``;
    when ``|ω|`` would exceed the limit, ω saturates and v drops to keep κ.
    A look-ahead point behind the robot gives a turn on the spot.

    Args:
        path_xy: ``(N, 2)`` world points, m (N ≥ 1; extra columns ignored).
        pose: robot pose.
        speed_mps: nominal speed along the path (e.g. the MPC's current ``v_max``).
        dt_s: decision period the critic was trained with.
    Returns:
        :class:`Action` (unpacks as ``v, ω``).
    """
    a_sp = action_space or ActionSpace()
    p = np.asarray(path_xy, dtype=np.float64)
    if p.ndim != 2 or p.shape[0] < 1 or p.shape[1] < 2:
        raise InputError(f"path_xy must have shape (N, 2) with N >= 1, got {p.shape}")
    p = p[:, :2]
    if not np.all(np.isfinite(p)):
        raise InputError("path_xy contains NaN or infinite values")
    if not (math.isfinite(speed_mps) and speed_mps >= 0):
        raise InputError(f"speed_mps must be finite and >= 0, got {speed_mps!r}")
    speed = float(np.clip(speed_mps, a_sp.v_min_mps, a_sp.v_max_mps))
    look = max(speed * dt_s, min_lookahead_m)
    # nearest vertex, then walk along the polyline
    k0 = int(np.argmin(np.hypot(p[:, 0] - pose.x_m, p[:, 1] - pose.y_m)))
    target = p[-1]
    acc = 0.0
    prev = np.array([pose.x_m, pose.y_m]) if k0 == 0 else p[k0]
    for k in range(k0, len(p)):
        seg = p[k] - prev
        L = float(np.hypot(*seg))
        if acc + L >= look and L > 0:
            target = prev + seg * (look - acc) / L
            break
        acc += L
        prev = p[k]
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    dx, dy = target[0] - pose.x_m, target[1] - pose.y_m
    x, y = c * dx + s * dy, -s * dx + c * dy
    d2 = x * x + y * y
    wmax = a_sp.omega_max_radps
    if d2 < 1e-12:
        return Action(a_sp.v_min_mps, 0.0)
    if x < 0 and abs(y) < abs(x):
        return Action(a_sp.v_min_mps, wmax if y >= 0 else -wmax)
    kappa = 2.0 * y / d2
    v, w = speed, speed * kappa
    if abs(w) > wmax:
        w = math.copysign(wmax, w)
        v = max(a_sp.v_min_mps, min(speed, wmax / abs(kappa)))
    return Action(float(v), float(w))
