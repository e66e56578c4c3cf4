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
from encomp._edt import bounded_sq_edt, clipped_ramp
from encomp._fastnp import nan_to_num  # np.nan_to_num, one pass
from encomp._memo import LastResults
from encomp.atave import AtaveConfig, AtaveResult, KnownThreat, ThreatBelief, ThreatBeliefConfig, assess
from encomp.control import SafetySupervisor, SupervisorConfig, obstacle_density, obstacle_points, threat_level
from encomp.errors import ConfigError, GoalError, InputError
from encomp.geometry import Pose2
from encomp.grid import GridSpec
from encomp.maps import MultiMap
from encomp.perception import FusedMap, PerceptionConfig
from encomp.perception.cloud import as_cloud_array
from encomp.perception.fusion import MAX_WINDOW_CELLS

__all__ = ["PlanConfig", "Plan", "plan", "GatedCritic", "default_critic", "threat_layers", "with_predicted_unknown", "with_geofence", "control_inputs", "supervised_command", "planner_config_for",
           "with_cover_attraction"]


@dataclass(frozen=True)
class PlanConfig:
    """Settings of one decision.

    Attributes:
        planner: registry name (``encomp``, ``phi-grid``, ``cover-only``, ``shortest``).
        use_critic: rank ``encomp`` candidates with the shipped CQL critic, gated by
            ``critic_tolerance`` (see :class:`GatedCritic`; falls back to φ-cost order,
            with a message, when no critic can be loaded).
        map_size_m, map_resolution_m: the map built from a point cloud (centred between
            the robot and the goal; None = sized to hold both: the start–goal distance
            + 24 m, at least 100 m). The window holds at most
            :data:`~encomp.perception.fusion.MAX_WINDOW_CELLS` cells per side.
        max_goal_distance_m: with a point cloud, a goal farther than this from the pose
            (m) is a :class:`~encomp.errors.GoalError` before any work: the map window is
            sized from that distance. A ground LiDAR sees ~100 m, so a goal much farther
            is out of reach of one decision; raise it for bigger given clouds.
        threat_prior_sigma_m: position uncertainty of threats given as positions.
    """

    planner: str = "encomp"
    use_critic: bool = True
    critic_tolerance: float = 0.1
    map_size_m: float | None = None
    map_resolution_m: float = 0.5
    max_goal_distance_m: float = 500.0
    threat_prior_sigma_m: float = 1.5
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    # a cost field for the planner (rho_reading="field"), and vantage points that gather a
    # known threat's prior mass (vantage_radius_m ≈ the prior's 1.3 σ); see the issue note
    atave: AtaveConfig = field(default_factory=lambda: AtaveConfig(rho_reading="field", vantage_radius_m=2.0))
    belief: ThreatBeliefConfig = field(default_factory=ThreatBeliefConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    planner_config: object = None  # a planners.registry.PlannerConfig, None = defaults
    #: φ assumed on never-observed cells (see :func:`threat_layers`); used unless planner_config is given
    unknown_phi: float = 0.5
    #: ``encomp`` plans on φ + cover_weight·(distance-to-cover penalty) (see :func:`with_cover_attraction`)
    cover_weight: float = 0.1

    def __post_init__(self) -> None:
        V.check_fields(self, map_resolution_m=V.positive, threat_prior_sigma_m=V.positive, max_goal_distance_m=V.positive,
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


# ------------------------------------------------------------------ shared stages
def threat_layers(maps: MultiMap, belief_p: np.ndarray, trajectory_xy, config: AtaveConfig) -> tuple[MultiMap, AtaveResult]:
    """ATAVE on ``maps``: returns the maps with ``belief``, ``tau``, ``phi`` added, and the result.

    φ is set to NaN on never-observed cells (NaN height): ATAVE's line of sight treats
    unknown cells as transparent, which makes every unexplored area look exposed; the
    planner prices NaN φ at its ``CostConfig.unknown_phi`` instead (a documented prior)."""
    res = assess(maps, belief_p, trajectory_xy=trajectory_xy, config=config)
    phi_m = np.where(np.isnan(np.asarray(maps["height"], dtype=np.float64)), np.nan, res.phi)
    return maps.with_layers(phi=phi_m, tau=res.tau, belief=res.belief), res


def with_cover_attraction(maps: MultiMap, weight: float, near_m: float = 2.0, far_m: float = 3.0,
                          cover_min: float = 0.5) -> MultiMap:
    """The planning cost for ``encomp``: ``φ + w·a`` (clipped to [0, 1]) where φ is known.

    ``a`` is 0 within ``near_m`` of a cover cell (``cover ≥ cover_min``), rises linearly
    to 1 at ``far_m`` and stays 1 beyond (centre distances, m): among hidden routes the
    one beside cover is cheaper (the paper's cover reward and its cover-utilization
    metric), and being closer than ``near_m`` earns nothing, so the robot does not
    scrape walls. With w = 0.1 (the default) and ``phi_weight`` 10 a metre away from cover costs 2 m
    of travel beside it. ATAVE's φ stays in ``phi_atave``. No cover cell: unchanged.
    """
    if weight <= 0 or "cover" not in maps:
        return maps
    if not 0 <= near_m < far_m:
        raise InputError(f"with_cover_attraction needs 0 <= near_m < far_m, got near_m={near_m!r}, far_m={far_m!r}")
    cover = nan_to_num(np.asarray(maps["cover"], dtype=np.float64), nan=0.0) >= cover_min
    if not cover.any():
        return maps
    a = _COVER_PENALTY(cover, float(maps.grid.resolution_m), float(near_m), float(far_m))
    phi = np.asarray(maps["phi"], dtype=np.float64)
    return maps.with_layers(phi_atave=phi, cover_attraction=1.0 - a, phi=np.clip(phi + weight * a, 0.0, 1.0))


def _cover_penalty(cover: np.ndarray, resolution_m: float, near_m: float, far_m: float) -> np.ndarray:
    reach = int(math.ceil(far_m / resolution_m)) + 1  # beyond it the penalty is 1 whatever the distance
    if reach <= 32:
        # exact squared distances up to ``reach`` cells (encomp._edt), the root taken as the EDT does
        # (one pass: clip((sqrt(d2)·res - near) / (far - near), 0, 1), inf beyond reach)
        return clipped_ramp(bounded_sq_edt(cover, reach), reach, resolution_m, near_m, far_m)
    else:
        from scipy import ndimage

        d_m = ndimage.distance_transform_edt(~cover) * resolution_m
    return np.clip((d_m - near_m) / (far_m - near_m), 0.0, 1.0)


# the cover layer changes only when a scan is fused: its EDT is memoized on its content
_COVER_PENALTY = LastResults(_cover_penalty, size=2)


def with_predicted_unknown(maps: MultiMap, phi_atave: np.ndarray, floor: float) -> MultiMap:
    """Fill never-observed cells of ``maps["phi"]`` with ``max(floor, φ_ATAVE)``.

    ATAVE's sight lines run over unknown cells as if they were open ground (they never
    occlude), so on a never-observed cell its φ is what the *known* occluders alone
    predict: a cell behind an observed wall or bush belt comes out hidden, one in the
    open comes out seen. That keeps the planner from preferring an unexplored open
    field to a known exposed strip, or a known exposed strip to the unexplored lee of
    a belt of cover (both happened with a flat ``unknown_phi``). ``floor`` (in [0, 1])
    is the premium for not having seen the cell: where the prediction says hidden, a
    metre there still costs ``1 + phi_weight·floor``. Observed cells are unchanged.

    Args:
        maps: with a ``phi`` layer, NaN on never-observed cells.
        phi_atave: ``maps.grid.shape`` ATAVE's φ on every cell (``AtaveResult.phi``).
    """
    if not 0.0 <= floor <= 1.0:
        raise InputError(f"with_predicted_unknown needs floor in [0, 1], got {floor!r}")
    phi_atave = np.asarray(phi_atave, dtype=np.float64)
    if phi_atave.shape != maps.grid.shape:
        raise InputError(f"with_predicted_unknown needs phi_atave of shape {maps.grid.shape}, got {phi_atave.shape}")
    phi = np.asarray(maps["phi"], dtype=np.float64)
    unknown = np.isnan(phi)
    if not unknown.any():
        return maps
    pred = np.maximum(floor, nan_to_num(phi_atave, nan=1.0))
    return maps.with_layers(phi=np.where(unknown, np.clip(pred, 0.0, 1.0), phi))


def with_geofence(maps: MultiMap, bounds_m) -> MultiMap:
    """Cells whose centres lie outside the operating area are not traversable.

    ``bounds_m``: ``(x_min, y_min, x_max, y_max)``, world frame, m (the mission's area,
    ``MissionContext.bounds_m``). Beyond it the LiDAR sees nothing, so those cells stay
    unknown, and where ATAVE predicts them hidden a route along the outside of the area
    is cheap (measured: forest seeds 5 and 6 drove along the world's southern edge, at
    y ≈ 0, until the time limit). The edge is not inflated: the robot's centre may come
    up to it. Other layers are unchanged.
    """
    b = np.asarray(bounds_m, dtype=np.float64).ravel()
    if b.shape != (4,) or not np.all(np.isfinite(b)) or b[2] <= b[0] or b[3] <= b[1]:
        raise InputError(f"bounds_m must be finite (x_min, y_min, x_max, y_max) with x_min < x_max and "
                         f"y_min < y_max, got {bounds_m!r}")
    X, Y = maps.grid.cell_centers()
    out = (X < b[0]) | (X > b[2]) | (Y < b[1]) | (Y > b[3])
    if not out.any():
        return maps
    trav = np.asarray(maps["traversable"], dtype=np.float64)
    return maps.with_layers(traversable=np.where(out, 0.0, trav))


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
_SUPERVISOR_CACHE: dict = {}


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


def _xy(value) -> str:
    a = np.asarray(value, dtype=np.float64).ravel()
    return f"({a[0]:.6g}, {a[1]:.6g})"


def _window_size(cfg: PlanConfig, goal_xy, d_goal: float) -> float:
    """The edge of the map window ``plan`` builds from a cloud, m; GoalError / ConfigError
    when the goal is too far or the window would have too many cells."""
    if d_goal > cfg.max_goal_distance_m:
        raise GoalError(f"goal_xy={_xy(goal_xy)} is {d_goal:.6g} m from the pose, beyond "
                        f"PlanConfig.max_goal_distance_m={cfg.max_goal_distance_m:g} m (the map window is sized from it)")
    size = cfg.map_size_m or max(100.0, d_goal + 24.0)
    cells = size / cfg.map_resolution_m
    if cells < 0.5:
        raise ConfigError(f"PlanConfig.map_size_m={cfg.map_size_m!r} is smaller than one cell of "
                          f"map_resolution_m={cfg.map_resolution_m!r} m")
    if cells > MAX_WINDOW_CELLS:
        if cfg.map_size_m is None and d_goal + 24.0 > 100.0:
            raise GoalError(f"goal_xy={_xy(goal_xy)} is {d_goal:.6g} m from the pose: the map window holding both "
                            f"({size:.6g} m at PlanConfig.map_resolution_m={cfg.map_resolution_m!r}) would be "
                            f"{cells:.4g} cells per side, more than {MAX_WINDOW_CELLS}")
        raise ConfigError(f"PlanConfig.map_size_m={cfg.map_size_m!r} (window {size:.6g} m) at "
                          f"map_resolution_m={cfg.map_resolution_m!r} would be {cells:.4g} cells per side, "
                          f"more than {MAX_WINDOW_CELLS}")
    return size


def _check_cloud(cloud) -> None:
    a = as_cloud_array(cloud, "cloud")
    if len(a) == 0:
        raise InputError("cloud is empty: no point to build the maps from")
    if not np.isfinite(a).all(axis=1).any():
        raise InputError(f"cloud has no finite point ({len(a)} rows, all with NaN or inf)")


def _check_call_inputs(threats, planner, ranker, current_command) -> None:
    scalar = isinstance(threats, (str, bytes)) or not hasattr(threats, "__iter__") or (
        isinstance(threats, np.ndarray) and threats.ndim == 0)
    if threats is not None and scalar:
        raise InputError(f"threats must be a sequence of (x, y) or KnownThreat, got {V.describe(threats)}")
    if planner is not None and not isinstance(planner, str) and not callable(getattr(planner, "plan", None)):
        raise InputError(f"planner must be a registry name or a planner instance (with .plan), got {V.describe(planner)}")
    if ranker is not None and not callable(getattr(ranker, "rank", None)):
        raise InputError(f"ranker must have a .rank method (planners.registry.Ranker), got {V.describe(ranker)}")
    u = V.as_float_array("current_command", current_command).ravel()
    if u.shape != (2,) or not np.all(np.isfinite(u)):
        raise InputError(f"current_command must be a finite (v_mps, omega_radps), got {V.describe(current_command)}")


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

    Raises:
        GoalError: with ``cloud``, ``goal_xy`` farther than ``config.max_goal_distance_m``
            from ``pose`` (or a window to hold both over ``MAX_WINDOW_CELLS`` per side);
            with ``maps``, ``goal_xy`` outside the maps' grid. Before any work.
        ConfigError: a bad ``config``, or ``map_size_m``/``map_resolution_m`` giving a window
            over ``MAX_WINDOW_CELLS`` cells per side.
        InputError: a malformed ``pose``, ``goal_xy``, ``cloud`` (wrong shape, empty, no
            finite point, none inside the window), ``maps``, ``belief``/``threats``,
            ``planner``, ``ranker``, ``current_command``, ``trajectory_xy`` or ``time_budget_s``;
            the message names the argument.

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
    goal = V.as_float_array("goal_xy", goal_xy).ravel()
    if goal.shape != (2,) or not np.all(np.isfinite(goal)):
        raise InputError(f"goal_xy must be a finite (x, y), got {goal_xy!r}")
    _check_call_inputs(threats, planner, ranker, current_command)
    d_goal = float(np.hypot(*(goal - pose.xy)))
    if maps is None:
        if cloud is None:
            raise InputError("give maps or cloud (a world-frame point cloud)")
        size = _window_size(cfg, goal_xy, d_goal)
        _check_cloud(cloud)
    elif not isinstance(maps, MultiMap):
        raise InputError(f"maps must be a MultiMap, got {type(maps).__name__}")
    elif not maps.grid.contains(goal):
        g = maps.grid
        raise GoalError(f"goal_xy={_xy(goal_xy)} is outside the map: x [{g.x_min_m}, {g.x_max_m}), "
                        f"y [{g.y_min_m}, {g.y_max_m}) m")
    timings: dict[str, float] = {}
    msg = []
    t0 = time.perf_counter()
    if maps is None:
        fused = FusedMap(size, cfg.map_resolution_m, cfg.perception, recenter_m=size, center_xy_m=tuple(0.5 * (pose.xy + goal)))
        fused.update(cloud, pose)
        maps = fused.to_multimap(tuple(goal))
        if not np.isfinite(maps["height"]).any():
            g = maps.grid
            raise InputError(f"cloud: no point lies in the map window x [{g.x_min_m}, {g.x_max_m}), "
                             f"y [{g.y_min_m}, {g.y_max_m}) m around pose and goal_xy")
        timings["perception_ms"] = (time.perf_counter() - t0) * 1e3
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
