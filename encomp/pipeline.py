"""``encomp.plan``: one decision from maps, the robot pose and the goal (top layer).

Stages, each timed (``Plan.timings_ms``):

1. **maps** — a ready :class:`~encomp.maps.MultiMap` (``traversable`` required;
   ``height``, ``cover``, ``shelter``, ``phi`` used when present), or a world-frame
   point cloud turned into maps by :mod:`encomp.perception` when that stage is
   installed.
2. **atave** — when the maps carry no ``phi`` layer and a threat belief
   (``belief_p``: per-cell probability, ``grid.shape``) is given, φ comes from
   :func:`encomp.atave.assess` (when that stage is installed).
3. **planning** — a planner from :mod:`planners.registry` (``encomp`` by
   default: OMPL candidates ranked by the critic when one is given, else by ∫φ).
   Pass a planner *instance* to keep its roadmap warm between calls.
4. **control** — the command for the chosen path: :mod:`encomp.control`'s
   supervisor (MPC + DWA) with the threat/density velocity limits when that
   stage is installed, else pure pursuit under the same kind of limits
   (:class:`PlanConfig` documents the fallback).

Conditions the loop must survive (goal unreachable, start blocked, no
candidate in the budget) come back as ``Plan.status`` with a zero command;
malformed input raises :class:`~encomp.errors.InputError`.

Example (runnable)::

    >>> import numpy as np
    >>> import encomp
    >>> from encomp.grid import GridSpec
    >>> from encomp.maps import MultiMap
    >>> g = GridSpec(0.0, 0.0, 0.5, (80, 80))
    >>> X, Y = g.cell_centers()
    >>> maps = MultiMap(g, {"traversable": np.ones(g.shape), "phi": (Y > 15.0).astype(float)})
    >>> p = encomp.plan(maps, encomp.Pose2(2.0, 10.0, 0.0), (38.0, 10.0))
    >>> p.status.value, p.path_m.shape[1], len(p.candidates) >= 1
    ('ok', 2, True)
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from encomp._validate import check_fields, non_negative, positive
from encomp.errors import ConfigError, InputError
from encomp.geometry import Pose2, wrap_angle
from encomp.maps import MultiMap

__all__ = ["PlanConfig", "Command", "Limits", "Plan", "plan"]


@dataclass(frozen=True)
class PlanConfig:
    """Configuration of :func:`plan`.

    Attributes:
        planner: registry name used when no planner instance is passed.
        planner_config: :class:`planners.registry.PlannerConfig` (``None``: defaults).
        lookahead_m: pure-pursuit look-ahead (fallback controller), m.
        v_max_mps, omega_max_radps: robot limits (Jackal: 2.0 m/s, 1.5 rad/s).
        v_threat_ratio, omega_threat_ratio: fallback limits at full threat are these
            fractions of the robot limits (linear in between; the paper's ``f_v``,
            ``f_ω`` are monotone non-increasing in threat and obstacle density).
        density_radius_m: radius of the obstacle-density and threat look-ups, m.
    """

    planner: str = "encomp"
    planner_config: object = None
    lookahead_m: float = 2.0
    v_max_mps: float = 2.0
    omega_max_radps: float = 1.5
    v_threat_ratio: float = 0.35
    omega_threat_ratio: float = 0.5
    density_radius_m: float = 3.0

    def __post_init__(self) -> None:
        check_fields(self, lookahead_m=positive, v_max_mps=positive, omega_max_radps=positive,
                     v_threat_ratio=non_negative, omega_threat_ratio=non_negative, density_radius_m=positive)
        if not isinstance(self.planner, str) or not self.planner:
            raise ConfigError(f"PlanConfig.planner must be a planner name, got {self.planner!r}")
        for name in ("v_threat_ratio", "omega_threat_ratio"):
            if getattr(self, name) > 1:
                raise ConfigError(f"PlanConfig.{name} must be in [0, 1], got {getattr(self, name)!r}")


@dataclass(frozen=True)
class Command:
    """Velocity command for the base: ``v_mps`` (m/s), ``omega_radps`` (rad/s), and who made it."""

    v_mps: float
    omega_radps: float
    source: str = "pure_pursuit"


@dataclass(frozen=True)
class Limits:
    """Velocity limits of this cycle and the inputs they came from (threat, density in [0, 1])."""

    v_max_mps: float
    omega_max_radps: float
    threat_level: float
    obstacle_density: float


@dataclass(frozen=True)
class Plan:
    """One decision of :func:`plan`.

    Attributes:
        status: :class:`planners.PlanStatus` of the planning stage.
        path_m: ``(N, 2)`` chosen path, world frame, m (``(0, 2)`` without a path).
        candidates, scores, chosen: every candidate, its score (higher is better) and
            the index of the chosen one (-1 without a path).
        command: the (v, ω) to apply now (zero without a path).
        limits: the velocity limits used.
        phi: the φ layer planned on (``grid.shape``; zeros when the maps have none).
        maps: the maps planned on.
        planner: registry name of the planner.
        timings_ms: per stage (``maps``, ``atave``, ``planning``, ``control``, ``total``), ms.
        message: detail for a non-OK status.
    """

    status: object
    path_m: np.ndarray
    candidates: tuple
    scores: np.ndarray
    chosen: int
    command: Command
    limits: Limits
    phi: np.ndarray
    maps: MultiMap
    planner: str
    timings_ms: dict = field(default_factory=dict)
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status.has_path


def _maps_from_cloud(cloud, grid, goal_xy):
    try:
        from encomp.perception import maps_from_points
    except (ModuleNotFoundError, ImportError):
        raise InputError("plan(cloud=...) needs encomp.perception (maps_from_points), which is not installed "
                         "in this build; pass ready maps instead") from None
    return maps_from_points(np.asarray(cloud, dtype=np.float64), grid, goal_xy_m=goal_xy)


def _phi_from_belief(maps: MultiMap, belief_p, goal_xy):
    try:
        from encomp.atave import assess
    except (ModuleNotFoundError, ImportError):
        raise InputError("maps has no 'phi' layer and encomp.atave is not installed in this build: "
                         "pass maps with a 'phi' layer") from None
    res = assess(maps, belief_p)  # ρ = τ without a predicted trajectory
    mm = res.as_multimap() if hasattr(res, "as_multimap") else res
    if "phi" not in mm:
        raise InputError("encomp.atave.assess returned no 'phi' layer")
    return maps.with_layers(phi=np.asarray(mm["phi"]))


def _limits(maps: MultiMap, phi: np.ndarray, pose: Pose2, path: np.ndarray, cfg: PlanConfig,
            blocked: np.ndarray) -> Limits:
    g = maps.grid
    X, Y = g.cell_centers()
    near = (X - pose.x_m) ** 2 + (Y - pose.y_m) ** 2 <= cfg.density_radius_m ** 2
    threat = float(np.clip(np.nanmax(np.where(near, phi, 0.0)) if near.any() else 0.0, 0.0, 1.0))
    density = float(blocked[near].mean()) if near.any() else 0.0
    level = max(threat, min(1.0, density / 0.3))  # 30 % occupied counts as dense
    v = cfg.v_max_mps * (1.0 - (1.0 - cfg.v_threat_ratio) * level)
    w = cfg.omega_max_radps * (1.0 - (1.0 - cfg.omega_threat_ratio) * level)
    return Limits(v, w, threat, density)


def _pure_pursuit(pose: Pose2, path: np.ndarray, lim: Limits, lookahead_m: float) -> Command:
    d = np.hypot(path[:, 0] - pose.x_m, path[:, 1] - pose.y_m)
    k0 = int(np.argmin(d))
    seg = np.hypot(*np.diff(path[k0:], axis=0).T) if len(path) - k0 > 1 else np.zeros(0)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    target = path[-1] if s[-1] <= lookahead_m else np.array(
        [np.interp(lookahead_m, s, path[k0:, 0]), np.interp(lookahead_m, s, path[k0:, 1])])
    dx, dy = target[0] - pose.x_m, target[1] - pose.y_m
    dist = math.hypot(dx, dy)
    if dist < 1e-6:
        return Command(0.0, 0.0)
    alpha = float(wrap_angle(math.atan2(dy, dx) - pose.yaw_rad))
    if abs(alpha) > math.pi / 2:  # turn on the spot first
        return Command(0.0, math.copysign(lim.omega_max_radps, alpha))
    v = lim.v_max_mps * math.cos(alpha) * min(1.0, dist / lookahead_m)
    omega = float(np.clip(2.0 * v * math.sin(alpha) / max(dist, 1e-6), -lim.omega_max_radps, lim.omega_max_radps))
    return Command(float(v), omega)


def _control(maps: MultiMap, phi, pose: Pose2, path: np.ndarray, cfg: PlanConfig, blocked, supervisor):
    """(Command, Limits): encomp.control's supervisor when available, else pure pursuit."""
    lim = _limits(maps, phi, pose, path, cfg, blocked)
    try:
        from encomp.control import SafetySupervisor, obstacle_density, obstacle_points, threat_level
    except (ModuleNotFoundError, ImportError):
        return _pure_pursuit(pose, path, lim, cfg.lookahead_m), lim
    g = maps.grid
    height = np.asarray(maps["height"]) if "height" in maps else np.where(blocked, 2.0, 0.0)
    t = float(threat_level(phi, g, pose, path_xy_m=path))
    d = float(obstacle_density(height, g, pose))
    sup = supervisor if supervisor is not None else SafetySupervisor()
    dec = sup.step(pose, path, threat=t, density=d, obstacles_xy_m=obstacle_points(height, g, pose))
    v, w = dec.command
    return Command(float(v), float(w), str(dec.source)), Limits(float(dec.v_max_mps), float(dec.omega_max_radps), t, d)


def plan(maps: MultiMap | None, pose, goal_xy, *, cloud=None, grid=None, belief_p=None,
         config: PlanConfig | None = None, planner=None, ranker=None, time_budget_s: float | None = None,
         supervisor=None) -> Plan:
    """One planning decision (see the module docstring for the stages).

    Args:
        maps: ready maps (``traversable`` at least); ``None`` with ``cloud`` and ``grid``.
        pose: robot :class:`~encomp.geometry.Pose2` (or ``(x, y, yaw)``), world frame.
        goal_xy: goal ``(x, y)``, m. A goal in an obstacle is replaced by the nearest
            free cell (status ``OK_SNAPPED``); one outside the map gives ``GOAL_OUTSIDE_MAP``.
        cloud: ``(N, 3)`` world-frame points (needs :mod:`encomp.perception`).
        grid: the grid to build maps on from ``cloud``.
        belief_p: threat belief per cell (needs :mod:`encomp.atave`) when ``maps`` has no ``phi``.
        config: :class:`PlanConfig`.
        planner: a planner instance from :func:`planners.registry.get` (keeps state, e.g.
            the OMPL roadmap, between calls) or a registry name; default ``config.planner``.
        ranker: the critic (or any :class:`planners.registry.Ranker`) for ``encomp``.
        time_budget_s: planning budget of this call (planner default when ``None``).
        supervisor: an :class:`encomp.control.SafetySupervisor` to keep between calls.
    """
    from planners import registry
    from planners.costs import inflate_blocked

    cfg = config if config is not None else PlanConfig()
    if not isinstance(cfg, PlanConfig):
        raise ConfigError(f"config must be a PlanConfig, got {type(cfg).__name__}")
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    try:
        p = pose if isinstance(pose, Pose2) else Pose2.from_array(pose)
    except (TypeError, ValueError):
        raise InputError(f"pose must be a Pose2 or (x, y[, yaw]), got {pose!r}") from None
    if maps is None:
        if cloud is None or grid is None:
            raise InputError("plan: give maps, or cloud and grid")
        maps = _maps_from_cloud(cloud, grid, goal_xy)
    if not isinstance(maps, MultiMap):
        raise InputError(f"maps must be a MultiMap, got {type(maps).__name__}")
    timings["maps"] = (time.perf_counter() - t0) * 1e3
    ta = time.perf_counter()
    if "phi" not in maps and belief_p is not None:
        maps = _phi_from_belief(maps, belief_p, goal_xy)
    timings["atave"] = (time.perf_counter() - ta) * 1e3

    tp = time.perf_counter()
    if planner is None or isinstance(planner, str):
        pcfg = cfg.planner_config if cfg.planner_config is not None else registry.PlannerConfig()
        pl = registry.get(planner or cfg.planner, pcfg)
    else:
        pl = planner
    res = pl.plan(maps, p, goal_xy, time_budget_s=time_budget_s, ranker=ranker)
    timings["planning"] = (time.perf_counter() - tp) * 1e3
    phi = np.nan_to_num(np.asarray(maps["phi"], dtype=np.float64), nan=1.0, posinf=1.0) if "phi" in maps \
        else np.zeros(maps.grid.shape)

    tc = time.perf_counter()
    trav = np.asarray(maps["traversable"], dtype=np.float64)
    blocked = inflate_blocked(np.nan_to_num(trav, nan=1.0) < 0.5, maps.grid.resolution_m,
                              pl.config.cost.robot_radius_m)
    if res.ok:
        command, limits = _control(maps, phi, p, res.path_m, cfg, blocked, supervisor)
    else:
        limits = _limits(maps, phi, p, np.zeros((0, 2)), cfg, blocked)
        command = Command(0.0, 0.0, "stop")
    timings["control"] = (time.perf_counter() - tc) * 1e3
    timings["total"] = (time.perf_counter() - t0) * 1e3
    return Plan(res.status, res.path_m, res.candidates, res.scores, res.chosen, command, limits, phi, maps,
                getattr(pl, "name", str(cfg.planner)), timings, res.message)
