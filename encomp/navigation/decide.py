"""One decision on planning maps: the planner, the critic behind its safety gate, and the
supervised command (pipeline layer; robot side). Shared by :func:`encomp.plan` and the
:class:`~encomp.Navigator`."""
from __future__ import annotations

import numpy as np

from encomp.control import SafetySupervisor, obstacle_density, obstacle_points, threat_level
from encomp.errors import ConfigError
from encomp.geometry import Pose2
from encomp.maps import MultiMap

__all__ = ["goal_in_window", "planner_config_for", "control_inputs", "supervised_command", "GatedCritic", "default_critic"]


def goal_in_window(goal_xy, grid) -> np.ndarray:
    """``(2,)`` the goal (world, m), or when the map window does not hold it, the point of the
    window nearest to it, one cell inside: a rolling window can leave the goal behind on a
    detour, and the planner then leads towards the goal instead of failing with
    GOAL_OUTSIDE_MAP and leaving the robot stopped (measured: forest seed 1 stood for 110 s)."""
    goal = np.asarray(goal_xy, dtype=np.float64)
    if grid.contains(goal):
        return goal
    x0, x1, y0, y1 = grid.extent_m
    m = grid.resolution_m
    return np.array([min(max(goal[0], x0 + m), x1 - m), min(max(goal[1], y0 + m), y1 - m)])


def planner_config_for(unknown_phi: float, base=None):
    """A ``PlannerConfig`` whose cost prices unobserved cells at ``unknown_phi``."""
    from dataclasses import replace as _replace

    from planners.registry import PlannerConfig

    base = base or PlannerConfig()
    cand = _replace(base.candidates, cost=_replace(base.candidates.cost, unknown_phi=float(unknown_phi)))
    return _replace(base, candidates=cand)


def control_inputs(maps: MultiMap, pose: Pose2, path_xy: np.ndarray) -> tuple[float, float, np.ndarray]:
    """``(threat_level, obstacle_density, obstacle_points)`` for the supervisor: threat from
    τ at and ahead of the robot along the path, obstacles from perception's ``obstacle``
    layer (body-height points above the ground, so a canopy overhead is not one), else
    from heights above the ground."""
    g = maps.grid
    if "obstacle" in maps:
        rel = maps["obstacle"]
    else:
        rel = maps["height"] - maps["ground"] if "ground" in maps else maps["height"]
    tl = threat_level(maps["tau"], g, pose, path_xy_m=path_xy if len(path_xy) >= 2 else None)
    dens = obstacle_density(rel, g, pose, ground_z_m=0.0)
    obst = obstacle_points(rel, g, pose, ground_z_m=0.0)
    return tl, dens, obst


def supervised_command(supervisor: SafetySupervisor, maps: MultiMap, pose: Pose2, path_xy: np.ndarray,
                       current_command=(0.0, 0.0)):
    """One supervised control step (MPC, DWA fallback) on ``path_xy``; returns
    ``(ControlDecision, threat_level, obstacle_density)``."""
    tl, dens, obst = control_inputs(maps, pose, path_xy)
    dec = supervisor.step(pose, path_xy, threat=tl, density=dens, current_command=current_command, obstacles_xy_m=obst)
    return dec, tl, dens


class GatedCritic:
    """The CQL critic as a safety-gated ranker (a ``planners.registry.Ranker``).

    Candidates whose objective (``∫ length + φ``) exceeds the cheapest one's by more than
    ``tolerance`` are ranked below every candidate inside the gate; inside it, the critic's
    conservative value ``min(Q1, Q2)`` orders them. Measured on ``urban`` (seed 0): ranking
    by the raw critic drove the robot through the open (94 % exposure, detected) while
    φ-cost ranking reached the goal unseen, so the critic only decides among candidates that
    ATAVE rates (nearly) as safe. ``tolerance=inf`` gives the paper's pure critic ranking.
    """

    def __init__(self, critic, tolerance: float = 0.1):
        if not (tolerance >= 0):
            raise ConfigError(f"GatedCritic.tolerance must be >= 0, got {tolerance!r}")
        self.critic = critic
        self.tolerance = float(tolerance)

    def rank(self, state, candidates) -> np.ndarray:
        cs = self.critic.observe(state.maps, state.pose, state.goal_xy)
        q = np.asarray(self.critic.rank(cs, [c.points_m for c in candidates]).q_min, dtype=np.float64)
        cost = np.array([c.cost for c in candidates], dtype=np.float64)
        ok = cost <= (1.0 + self.tolerance) * np.min(cost) + 1e-9
        span = float(np.ptp(q)) + 1.0
        return np.where(ok, q, q - 1e3 * span)  # finite, and every gated-out score below every kept one


_CRITIC_CACHE: dict = {}


def default_critic(tolerance: float = 0.1):
    """``(GatedCritic | None, message)``: the shipped critic behind the safety gate, loaded
    once per process; ``None`` with the reason when it cannot be loaded (φ-cost ranking)."""
    if tolerance not in _CRITIC_CACHE:
        try:
            from learned import load_default_critic

            _CRITIC_CACHE[tolerance] = (GatedCritic(load_default_critic(), tolerance), "")
        except Exception as exc:
            _CRITIC_CACHE[tolerance] = (None, f"critic unavailable ({type(exc).__name__}: {exc}); ranked by φ cost")
    return _CRITIC_CACHE[tolerance]
