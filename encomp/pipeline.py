"""``encomp.plan()``: one covert-navigation decision from one set of inputs (top layer).

The same stage functions drive the closed loop (:class:`encomp.Navigator`), so a
decision made here equals the one the Navigator makes from the same maps.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from encomp import _validate as V
from encomp.atave import AtaveConfig, AtaveResult, KnownThreat, ThreatBelief, ThreatBeliefConfig
from encomp.control import SafetySupervisor, SupervisorConfig
from encomp.errors import ConfigError, InputError
from encomp.geometry import Pose2
from encomp.grid import GridSpec
from encomp.maps import MultiMap
from encomp.navigation import (control_inputs, default_critic, planner_config_for, supervised_command, threat_layers,
                               with_cover_attraction)
from encomp.perception import FusedMap, PerceptionConfig

__all__ = ["PlanConfig", "Plan", "plan"]


@dataclass(frozen=True)
class PlanConfig:
    """Settings of one decision.

    Attributes:
        planner: registry name (``encomp``, ``phi-grid``, ``cover-only``, ``shortest``).
        use_critic: rank ``encomp`` candidates with the shipped CQL critic, gated by
            ``critic_tolerance`` (see :class:`GatedCritic`; falls back to φ-cost order,
            with a message, when no critic can be loaded).
        map_size_m, map_resolution_m: the map built from a point cloud (centred between
            the robot and the goal; None = sized to hold both).
        threat_prior_sigma_m: position uncertainty of threats given as positions.
    """

    planner: str = "encomp"
    use_critic: bool = True
    critic_tolerance: float = 0.1
    map_size_m: float | None = None
    map_resolution_m: float = 0.5
    threat_prior_sigma_m: float = 1.5
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    atave: AtaveConfig = field(default_factory=AtaveConfig)
    belief: ThreatBeliefConfig = field(default_factory=ThreatBeliefConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    planner_config: object = None  # a planners.registry.PlannerConfig, None = defaults
    #: φ assumed on never-observed cells (see :func:`threat_layers`); used unless planner_config is given
    unknown_phi: float = 0.5
    #: ``encomp`` plans on φ + cover_weight·(distance-to-cover penalty) (see :func:`with_cover_attraction`)
    cover_weight: float = 0.1

    def __post_init__(self) -> None:
        V.check_fields(self, map_resolution_m=V.positive, threat_prior_sigma_m=V.positive,
                       unknown_phi=(V.in_range, 0.0, 1.0), cover_weight=(V.in_range, 0.0, 1.0))
        if self.map_size_m is not None:
            V.positive("PlanConfig", "map_size_m", self.map_size_m)
        if not isinstance(self.planner, str) or not self.planner:
            raise ConfigError(f"PlanConfig.planner must be a planner name, got {self.planner!r}")


@dataclass(frozen=True)
class Plan:
    """One decision.

    Attributes:
        planner: the registry name of the planner that decided.
        status: the planner's status value (``ok``, ``ok_snapped``, ``start_blocked``,
            ``goal_blocked``, ``goal_unreachable``, ``no_candidates_in_budget``, ...).
        path_m: ``(N, 2)`` chosen world path (empty without a path).
        candidates: every candidate (``planners.Candidate``), ``scores`` higher is better,
            ``chosen`` the index of ``path_m`` among them (-1 none).
        ranked_by: ``"critic"`` or ``"phi-cost"``.
        command: ``(v_mps, omega_radps)`` for the first control step; ``control_source``
            ``mpc``, ``dwa`` or ``stop``.
        v_max_mps, omega_max_radps: the threat-dependent limits of this decision.
        threat_level, obstacle_density: the inputs of ``f_v``/``f_ω``, in [0, 1].
        maps: the MultiMap used (perception layers + ``belief``, ``tau``, ``phi``).
        atave: the full ATAVE result (τ, ρ, φ, vantage points); None when the maps brought φ.
        timings_ms: per stage, ms.
        message: detail for non-OK statuses and fallbacks.
    """

    status: str
    planner: str
    path_m: np.ndarray
    candidates: tuple
    scores: np.ndarray
    chosen: int
    ranked_by: str
    command: tuple[float, float]
    control_source: str
    v_max_mps: float
    omega_max_radps: float
    threat_level: float
    obstacle_density: float
    maps: MultiMap
    atave: AtaveResult | None
    timings_ms: dict
    message: str = ""

    @property
    def ok(self) -> bool:
        return len(self.path_m) >= 2

    @property
    def phi(self) -> np.ndarray:
        """ATAVE's φ (``encomp`` plans on φ plus a cover-attraction term, kept in ``maps['phi']``)."""
        return self.maps["phi_atave"] if "phi_atave" in self.maps else self.maps["phi"]


_SUPERVISOR_CACHE: dict = {}


def _supervisor(config: SupervisorConfig) -> SafetySupervisor:
    """One supervisor (and so one built CasADi solver) per config: ``plan()`` is called
    once per decision and must not rebuild the MPC each time."""
    try:
        if config not in _SUPERVISOR_CACHE:
            _SUPERVISOR_CACHE[config] = SafetySupervisor(config)
        return _SUPERVISOR_CACHE[config]
    except TypeError:  # an unhashable custom config: build it for this call
        return SafetySupervisor(config)


def _belief_from(belief, threats, grid: GridSpec, cfg: PlanConfig) -> np.ndarray:
    if belief is not None and threats is not None:
        raise InputError("give either belief or threats, not both")
    if belief is None:
        known = []
        for k, t in enumerate(threats if threats is not None else ()):
            if isinstance(t, KnownThreat):
                known.append(t)
            else:
                a = np.asarray(t, dtype=np.float64).ravel()
                if a.shape != (2,) or not np.all(np.isfinite(a)):
                    raise InputError(f"threats[{k}] must be a KnownThreat or a finite (x, y), got {t!r}")
                known.append(KnownThreat((a[0], a[1]), sigma_m=cfg.threat_prior_sigma_m))
        return ThreatBelief.from_prior(grid, known, cfg.belief).p
    if isinstance(belief, ThreatBelief):
        if not belief.grid.same_as(grid):
            raise InputError(f"belief grid {belief.grid} does not match the maps' grid {grid}")
        return belief.p
    p = np.asarray(belief, dtype=np.float64)
    if p.shape != grid.shape:
        raise InputError(f"belief has shape {p.shape}, the maps' grid needs {grid.shape}")
    return p


def plan(maps: MultiMap | None = None, pose=None, goal_xy=None, *, cloud: np.ndarray | None = None,
         belief=None, threats=None, config: PlanConfig | None = None, planner=None, ranker=None,
         trajectory_xy=None, current_command=(0.0, 0.0), time_budget_s: float | None = None) -> Plan:
    """One decision: maps (given, or from a world-frame point cloud), ATAVE, candidates,
    ranking, and the first control command.

    Args:
        maps: a ready MultiMap with at least ``height`` and ``traversable`` (perception
            output); when it already has a ``phi`` layer and neither ``belief`` nor
            ``threats`` is given, that φ is used as is (ATAVE is skipped).
        cloud: ``(N, 3)`` world-frame LiDAR points, instead of ``maps``.
        pose: robot ``Pose2`` (or ``(x, y, yaw)``), world frame.
        goal_xy: goal ``(x, y)``, m.
        belief: a :class:`~encomp.atave.ThreatBelief` or ``(nx, ny)`` probabilities on the maps' grid,
            or ``threats``: known threat positions ``[(x, y), ...]`` / ``KnownThreat`` priors.
        planner: a planner instance (keeps its roadmap warm across calls), a registry name,
            or None for ``config.planner``.
        ranker: the CQL critic (``learned.Critic``) or any ``planners.registry.Ranker``; None loads
            the shipped critic for ``encomp`` when ``config.use_critic``.
        trajectory_xy: the previously planned path (ρ's trajectory); None: ρ = τ.

    Returns:
        a :class:`Plan`; conditions the loop must survive come back as ``status``.

    Example::

        >>> import numpy as np, encomp
        >>> from encomp.sim import Simulator, load_scenario
        >>> sim = Simulator(load_scenario("urban"), seed=0)
        >>> scan = sim.scan()
        >>> p = encomp.plan(cloud=scan.points_world, pose=sim.pose, goal_xy=sim.scenario.goal_xy,
        ...                 threats=[t.waypoints[0] for t in sim.scenario.threats])
        >>> p.status in ("ok", "ok_snapped"), p.command[0] >= 0.0
        (True, True)
    """
    cfg = config or PlanConfig()
    if not isinstance(cfg, PlanConfig):
        raise ConfigError(f"config must be a PlanConfig, got {type(cfg).__name__}")
    if pose is None or goal_xy is None:
        raise InputError(f"plan needs pose and goal_xy, got pose={pose!r}, goal_xy={goal_xy!r}")
    if not isinstance(pose, Pose2):
        try:
            pose = Pose2.from_array(pose)
        except (TypeError, ValueError):
            raise InputError(f"pose must be a Pose2 or (x, y[, yaw]), got {pose!r}") from None
    goal = np.asarray(goal_xy, dtype=np.float64).ravel()
    if goal.shape != (2,) or not np.all(np.isfinite(goal)):
        raise InputError(f"goal_xy must be a finite (x, y), got {goal_xy!r}")
    timings: dict[str, float] = {}
    msg = []
    t0 = time.perf_counter()
    if maps is None:
        if cloud is None:
            raise InputError("give maps or cloud (a world-frame point cloud)")
        size = cfg.map_size_m or max(100.0, float(np.hypot(*(goal - pose.xy))) + 24.0)
        fused = FusedMap(size, cfg.map_resolution_m, cfg.perception, recenter_m=size, center_xy_m=tuple(0.5 * (pose.xy + goal)))
        fused.update(cloud, pose)
        maps = fused.to_multimap(tuple(goal))
        timings["perception_ms"] = (time.perf_counter() - t0) * 1e3
    elif not isinstance(maps, MultiMap):
        raise InputError(f"maps must be a MultiMap, got {type(maps).__name__}")
    elif "goal_dist" not in maps:
        from encomp.perception import goal_layers

        maps = maps.with_layers(**goal_layers(maps.grid, tuple(goal)))
    t0 = time.perf_counter()
    if "phi" in maps and belief is None and threats is None:
        ares = None  # the caller's φ
        if "tau" not in maps:
            maps = maps.with_layers(tau=np.nan_to_num(np.asarray(maps["phi"], dtype=np.float64)))
    else:
        p = _belief_from(belief, threats, maps.grid, cfg)
        maps, ares = threat_layers(maps, p, trajectory_xy, cfg.atave)
    timings["atave_ms"] = (time.perf_counter() - t0) * 1e3
    if planner is None or isinstance(planner, str):
        from planners.registry import get

        planner = get(planner or cfg.planner, cfg.planner_config or planner_config_for(cfg.unknown_phi))
    critic = ranker
    if critic is None and cfg.use_critic and getattr(planner, "name", cfg.planner) == "encomp":
        critic, cmsg = default_critic(cfg.critic_tolerance)
        if cmsg:
            msg.append(cmsg)
    if getattr(planner, "name", "") == "encomp" and ares is not None:
        maps = with_cover_attraction(maps, cfg.cover_weight)
    t0 = time.perf_counter()
    pr = planner.plan(maps, pose, goal, ranker=critic, time_budget_s=time_budget_s)
    timings["planner_ms"] = (time.perf_counter() - t0) * 1e3
    timings.update({f"planner.{k}": v for k, v in pr.timings_ms.items()})
    if pr.message:
        msg.append(pr.message)
    t0 = time.perf_counter()
    path = np.asarray(pr.path_m, dtype=np.float64).reshape(-1, 2)
    sup = _supervisor(cfg.supervisor)
    if len(path) >= 2:
        dec, tl, dens = supervised_command(sup, maps, pose, path, current_command)
        cmd, src, vmax, wmax = dec.command, dec.source, dec.v_max_mps, dec.omega_max_radps
        if dec.reason:
            msg.append(f"control: {dec.reason}")
    else:
        tl, dens, _ = control_inputs(maps, pose, path)
        from encomp.control import f_omega, f_v

        cmd, src = (0.0, 0.0), "stop"
        vmax, wmax = float(f_v(tl, dens, cfg.supervisor.limits)), float(f_omega(tl, dens, cfg.supervisor.limits))
    timings["control_ms"] = (time.perf_counter() - t0) * 1e3
    ranked = "critic" if critic is not None and pr.planner == "encomp" else "phi-cost"
    return Plan(status=pr.status.value, planner=pr.planner, path_m=path, candidates=tuple(pr.candidates), scores=np.asarray(pr.scores),
                chosen=int(pr.chosen), ranked_by=ranked, command=(float(cmd[0]), float(cmd[1])), control_source=src,
                v_max_mps=float(vmax), omega_max_radps=float(wmax), threat_level=float(tl), obstacle_density=float(dens),
                maps=maps, atave=ares, timings_ms=timings, message="; ".join(msg))
