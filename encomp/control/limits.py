"""Threat- and density-dependent velocity limits (paper: Threat-Aware Cover-Based Planning).

The paper writes ``v_x' = f_v(threat_level, obstacle_density)`` and
``ω_z' = f_ω(threat_level, obstacle_density)`` with both arguments in [0, 1]
and leaves the functions open. encomp-nav uses a separable, piecewise-linear
form that is monotone non-increasing in both arguments::

    s_t(t) = 1                                   if t <= t0   ("minimal threat")
           = 1 - (1 - r_t) * (t - t0) / (1 - t0) otherwise
    s_d(d) = 1 - (1 - r_d) * min(d / d_sat, 1)
    f_v(t, d) = max(v_floor, v_robot_max * s_t(t) * s_d(d))
    f_ω(t, d) = max(ω_floor, ω_robot_max * s_tω(t) * s_dω(d))

``r_t`` is the fraction of the robot's speed left at threat level 1,
``r_d`` the fraction left once the obstacle density reaches ``d_sat``; the
shape's constants are this module's upper-case names (``t0 = MINIMAL_THREAT``,
``r_t = V_RATIO_THREAT``, ...), the robot's top speed and yaw rate are the
:class:`VelocityLimitConfig`. Threat 1 in the open gives 0.7 m/s (35 % of
2.0 m/s) and 0.75 rad/s; a dense area (≥ 30 % occupied) halves the speed again.

Also here: the two inputs, computed from arrays on a :class:`~encomp.grid.GridSpec`:
:func:`threat_level` (max of a φ or τ layer at and ahead of the robot) and
:func:`obstacle_density` (share of occupied cells around the robot in the height map).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from encomp import _validate as V
from encomp.errors import ConfigError, InputError
from encomp.grid import GridSpec

__all__ = ["VelocityLimitConfig", "VelocityLimits", "f_v", "f_omega", "velocity_limits",
           "threat_level", "obstacle_density", "obstacle_points"]


#: ``t0``: at or below this threat level the full range is allowed ("minimal threat")
MINIMAL_THREAT = 0.1
#: share of the top speed / yaw rate left at threat 1: slow enough that a seen robot is not a
#: fast-moving target, fast enough to leave the exposed stretch (0.7 m/s, 0.75 rad/s on a Jackal)
V_RATIO_THREAT = 0.35
OMEGA_RATIO_THREAT = 0.5
#: share left once the obstacle density reaches DENSITY_SATURATION (a third of the cells around
#: the robot occupied): the MPC and the DWA need the time to steer between objects
V_RATIO_DENSITY = 0.5
OMEGA_RATIO_DENSITY = 0.7
DENSITY_SATURATION = 0.3
#: never limit below these, so the robot still makes progress under threat in clutter
V_FLOOR_MPS = 0.2
OMEGA_FLOOR_RADPS = 0.3


@dataclass(frozen=True)
class VelocityLimitConfig:
    """The robot's box that ``f_v`` and ``f_ω`` scale down (see the module docstring).

    Attributes:
        v_robot_max_mps: robot top speed, m/s (Jackal 2.0 m/s), >= ``V_FLOOR_MPS``.
        omega_robot_max_radps: robot top yaw rate, rad/s (Jackal 1.5 rad/s), >= ``OMEGA_FLOOR_RADPS``.

    Raises:
        ConfigError: a top speed or yaw rate below its floor (names the field and the value).
    """

    v_robot_max_mps: float = 2.0
    omega_robot_max_radps: float = 1.5

    def __post_init__(self) -> None:
        V.check_fields(self, v_robot_max_mps=V.positive, omega_robot_max_radps=V.positive)
        if self.v_robot_max_mps < V_FLOOR_MPS:
            raise ConfigError(f"VelocityLimitConfig.v_robot_max_mps must be >= the floor {V_FLOOR_MPS} m/s, "
                              f"got {self.v_robot_max_mps!r}")
        if self.omega_robot_max_radps < OMEGA_FLOOR_RADPS:
            raise ConfigError(f"VelocityLimitConfig.omega_robot_max_radps must be >= the floor {OMEGA_FLOOR_RADPS} "
                              f"rad/s, got {self.omega_robot_max_radps!r}")


@dataclass(frozen=True)
class VelocityLimits:
    """Limits for one control cycle: ``v ∈ [0, v_max_mps]``, ``|ω| <= omega_max_radps``."""

    v_max_mps: float
    omega_max_radps: float
    threat_level: float
    obstacle_density: float


def _unit(name: str, value) -> np.ndarray:
    a = V.as_float_array(name, value)
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be finite, got {value!r}")
    if np.any(a < 0.0) or np.any(a > 1.0):
        raise InputError(f"{name} must be in [0, 1], got {value!r}")
    return a


def _scale_threat(t: np.ndarray, t0: float, ratio: float) -> np.ndarray:
    return np.where(t <= t0, 1.0, 1.0 - (1.0 - ratio) * (t - t0) / (1.0 - t0))


def _scale_density(d: np.ndarray, d_sat: float, ratio: float) -> np.ndarray:
    return 1.0 - (1.0 - ratio) * np.minimum(d / d_sat, 1.0)


def _out(a: np.ndarray):
    return float(a) if a.ndim == 0 else a


def f_v(threat: float | np.ndarray, density: float | np.ndarray,
        config: VelocityLimitConfig = VelocityLimitConfig()):
    """Linear-speed limit, m/s, for threat level and obstacle density in [0, 1] (scalars or arrays).

    Raises :class:`InputError` for NaN or values outside [0, 1].
    """
    t, d = _unit("threat", threat), _unit("density", density)
    v = config.v_robot_max_mps * _scale_threat(t, MINIMAL_THREAT, V_RATIO_THREAT) * _scale_density(
        d, DENSITY_SATURATION, V_RATIO_DENSITY)
    return _out(np.maximum(V_FLOOR_MPS, v))


def f_omega(threat: float | np.ndarray, density: float | np.ndarray,
            config: VelocityLimitConfig = VelocityLimitConfig()):
    """Yaw-rate limit, rad/s (symmetric, ``|ω| <= f_ω``), same arguments as :func:`f_v`."""
    t, d = _unit("threat", threat), _unit("density", density)
    w = config.omega_robot_max_radps * _scale_threat(t, MINIMAL_THREAT, OMEGA_RATIO_THREAT) * _scale_density(
        d, DENSITY_SATURATION, OMEGA_RATIO_DENSITY)
    return _out(np.maximum(OMEGA_FLOOR_RADPS, w))


def velocity_limits(threat: float, density: float,
                    config: VelocityLimitConfig = VelocityLimitConfig()) -> VelocityLimits:
    """Both limits for one cycle as a typed record (``threat``, ``density``: scalars in [0, 1])."""
    threat = V.finite_scalar("threat", threat, lo=0.0, hi=1.0)
    density = V.finite_scalar("density", density, lo=0.0, hi=1.0)
    return VelocityLimits(float(f_v(threat, density, config)), float(f_omega(threat, density, config)),
                          float(threat), float(density))


def _pose_xy_yaw(pose) -> tuple[float, float, float]:
    a = V.as_float_array("pose", pose.as_array() if hasattr(pose, "as_array") else pose).ravel()
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"pose must be a Pose2 or 3 finite numbers (x, y, yaw), got {pose!r}")
    return float(a[0]), float(a[1]), float(a[2])


def threat_level(layer: np.ndarray, grid: GridSpec, pose, *, path_xy_m: np.ndarray | None = None,
                 lookahead_m: float = 4.0, step_m: float | None = None, normalizer: float = 1.0) -> float:
    """Threat level in [0, 1] at and ahead of the robot from a φ or τ layer.

    The maximum of ``layer / normalizer`` over points from the robot forward
    ``lookahead_m`` metres: along ``path_xy_m`` (``(N, 2)``, world frame, from
    the point nearest the robot on) when given, else along the robot's heading.
    NaN (unobserved) cells and points off the grid count as 0; the result is
    clipped to [0, 1]. τ and φ are already in [0, 1], so ``normalizer=1``.

    Args:
        layer: ``grid.shape`` array (``τ`` or ``φ``), indexed ``[i, j]``.
        grid: the grid of ``layer``.
        pose: robot pose (``Pose2`` or ``(x, y, yaw)``), world frame.
    """
    a = grid.check_layer("threat layer", layer)
    x, y, yaw = _pose_xy_yaw(pose)
    V.positive("threat_level", "lookahead_m", lookahead_m)
    V.positive("threat_level", "normalizer", normalizer)
    step = grid.resolution_m * 0.5 if step_m is None else V.positive("threat_level", "step_m", step_m)
    if path_xy_m is not None:
        p = V.as_float_array("path_xy_m", path_xy_m)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 1 or not np.all(np.isfinite(p)):
            raise InputError(f"path_xy_m must be a finite (N, 2) array, got shape {p.shape}")
        k = int(np.argmin(np.hypot(p[:, 0] - x, p[:, 1] - y)))
        pts = np.vstack([[x, y], p[k:]])
        seg = np.hypot(np.diff(pts[:, 0]), np.diff(pts[:, 1]))
        s = np.concatenate([[0.0], np.cumsum(seg)])
        q = np.arange(0.0, min(lookahead_m, s[-1]) + 1e-9, step)
        samples = np.column_stack([np.interp(q, s, pts[:, 0]), np.interp(q, s, pts[:, 1])])
    else:
        q = np.arange(0.0, lookahead_m + 1e-9, step)
        samples = np.column_stack([x + q * math.cos(yaw), y + q * math.sin(yaw)])
    ij = grid.world_to_cell(samples)
    ok = grid.in_bounds(ij)
    if not np.any(ok):
        return 0.0
    vals = np.asarray(a, dtype=np.float64)[ij[ok, 0], ij[ok, 1]] / normalizer
    vals = vals[np.isfinite(vals)]
    return float(np.clip(vals.max(), 0.0, 1.0)) if len(vals) else 0.0


def _disc(grid: GridSpec, x: float, y: float, radius_m: float) -> tuple[slice, slice, np.ndarray]:
    i0, j0 = grid.world_to_cell(np.array([x - radius_m, y - radius_m]))
    i1, j1 = grid.world_to_cell(np.array([x + radius_m, y + radius_m]))
    i0, j0 = max(int(i0), 0), max(int(j0), 0)
    i1, j1 = min(int(i1), grid.nx - 1), min(int(j1), grid.ny - 1)
    if i1 < i0 or j1 < j0:
        return slice(0, 0), slice(0, 0), np.zeros((0, 0), bool)
    si, sj = slice(i0, i1 + 1), slice(j0, j1 + 1)
    cx = grid.x_min_m + (np.arange(i0, i1 + 1) + 0.5) * grid.resolution_m
    cy = grid.y_min_m + (np.arange(j0, j1 + 1) + 0.5) * grid.resolution_m
    mask = (cx[:, None] - x) ** 2 + (cy[None, :] - y) ** 2 <= radius_m ** 2
    return si, sj, mask


def obstacle_density(height: np.ndarray, grid: GridSpec, pose, *, radius_m: float = 3.0,
                     obstacle_height_m: float = 0.3, ground_z_m: float | None = None) -> float:
    """Obstacle density in [0, 1] around the robot from the height map.

    The share of observed cells within ``radius_m`` of the robot whose height
    exceeds the ground by more than ``obstacle_height_m``. The ground is
    ``ground_z_m`` when given, else the lowest observed height in the disc
    (the LiDAR sees the ground near the robot). NaN cells are unobserved and
    left out; no observed cell gives 0.

    Args:
        height: ``grid.shape`` max-z layer, m, NaN unobserved.
    """
    h = V.as_float_array("height", grid.check_layer("height", height))
    x, y, _ = _pose_xy_yaw(pose)
    V.positive("obstacle_density", "radius_m", radius_m)
    V.non_negative("obstacle_density", "obstacle_height_m", obstacle_height_m)
    si, sj, mask = _disc(grid, x, y, radius_m)
    win = h[si, sj]
    obs = mask & np.isfinite(win)
    if not np.any(obs):
        return 0.0
    g = float(np.min(win[obs])) if ground_z_m is None else V.finite("obstacle_density", "ground_z_m", ground_z_m)
    return float(np.count_nonzero(win[obs] - g > obstacle_height_m) / np.count_nonzero(obs))


def obstacle_points(height: np.ndarray, grid: GridSpec, pose, *, radius_m: float = 6.0,
                    obstacle_height_m: float = 0.3, ground_z_m: float | None = None,
                    max_points: int = 64) -> np.ndarray:
    """World ``(K, 2)`` centres of obstacle cells within ``radius_m``, nearest first (``K <= max_points``).

    Same obstacle test as :func:`obstacle_density`; feeds the MPC clearance
    parameters and the DWA.
    """
    h = V.as_float_array("height", grid.check_layer("height", height))
    x, y, _ = _pose_xy_yaw(pose)
    V.positive("obstacle_points", "radius_m", radius_m)
    V.non_negative("obstacle_points", "obstacle_height_m", obstacle_height_m)
    if ground_z_m is not None:
        V.finite("obstacle_points", "ground_z_m", ground_z_m)
    si, sj, mask = _disc(grid, x, y, radius_m)
    win = h[si, sj]
    obs = mask & np.isfinite(win)
    if not np.any(obs):
        return np.zeros((0, 2))
    g = float(np.min(win[obs])) if ground_z_m is None else float(ground_z_m)
    ii, jj = np.nonzero(obs & (win - g > obstacle_height_m))
    if len(ii) == 0:
        return np.zeros((0, 2))
    ij = np.column_stack([ii + si.start, jj + sj.start])
    pts = grid.cell_to_world(ij)
    order = np.argsort(np.hypot(pts[:, 0] - x, pts[:, 1] - y), kind="stable")
    return pts[order[:max_points]]
