"""``encomp.plan()``: one covert-navigation decision from one set of inputs (pipeline layer).

``plan`` is the :class:`~encomp.Navigator`'s decision on one set of inputs: the same
:class:`~encomp.navigator.NavigatorConfig` with the same defaults, the same
:class:`~encomp.navigation.MapBuilder` (fusion, geofence, belief, τ/φ, never-observed
cells priced by ATAVE's prediction, the cover attraction), the same planner (seeded,
no wall-clock cut unless asked), the same gated critic and the same supervisor. The
Navigator's first decision of a mission equals ``plan`` on its first scan
(registered at its pose), its pose and its ``MissionContext``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from encomp import _validate as V
from encomp.atave import AtaveResult, KnownThreat
from encomp.control import SafetySupervisor, f_omega, f_v
from encomp.errors import ConfigError, GoalError, InputError
from encomp.geometry import Pose2
from encomp.maps import MultiMap
from encomp.navigation import MapBuilder, control_inputs, default_critic, goal_in_window, supervised_command
from encomp.navigator import NavigatorConfig
from encomp.perception.cloud import as_cloud_array
from encomp.types import MissionContext

__all__ = ["Plan", "plan"]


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


def _xy(value) -> str:
    a = np.asarray(value, dtype=np.float64).ravel()
    return f"({a[0]:.6g}, {a[1]:.6g})"


def _known_threats(threats, cfg: NavigatorConfig) -> tuple[np.ndarray, list[KnownThreat]]:
    """``(M, 2)`` positions and the priors of ``threats`` (positions or KnownThreat)."""
    scalar = isinstance(threats, (str, bytes)) or not hasattr(threats, "__iter__") or (
        isinstance(threats, np.ndarray) and threats.ndim == 0)
    if scalar:
        raise InputError(f"threats must be a sequence of (x, y) or KnownThreat, got {V.describe(threats)}")
    known = []
    for k, t in enumerate(threats):
        if isinstance(t, KnownThreat):
            known.append(t)
            continue
        a = V.as_float_array(f"threats[{k}]", t).ravel()
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise InputError(f"threats[{k}] must be a KnownThreat or a finite (x, y), got {t!r}")
        known.append(KnownThreat((a[0], a[1]), sigma_m=cfg.maps.threat_prior_sigma_m))
    xy = np.array([t.xy_m for t in known], dtype=np.float64).reshape(-1, 2)
    return xy, known


def _check_cloud(cloud) -> np.ndarray:
    a = as_cloud_array(cloud, "cloud")
    if len(a) == 0:
        raise InputError("cloud is empty: no point to build the maps from")
    if not np.isfinite(a).all(axis=1).any():
        raise InputError(f"cloud has no finite point ({len(a)} rows, all with NaN or inf)")
    return a


def _check_call_inputs(planner, ranker, current_command) -> None:
    if planner is not None and not isinstance(planner, str) and not callable(getattr(planner, "plan", None)):
        raise InputError(f"planner must be a registry name or a planner instance (with .plan), got {V.describe(planner)}")
    if ranker is not None and not callable(getattr(ranker, "rank", None)):
        raise InputError(f"ranker must have a .rank method (planners.registry.Ranker), got {V.describe(ranker)}")
    u = V.as_float_array("current_command", current_command).ravel()
    if u.shape != (2,) or not np.all(np.isfinite(u)):
        raise InputError(f"current_command must be a finite (v_mps, omega_radps), got {V.describe(current_command)}")


def plan(maps: MultiMap | None = None, pose=None, goal_xy=None, *, cloud: np.ndarray | None = None,
         belief=None, threats=None, context: MissionContext | None = None, config: NavigatorConfig | None = None,
         planner=None, ranker=None, trajectory_xy=None, detections_xy=None, bounds_m=None,
         current_command=(0.0, 0.0), time_budget_s: float | None = None, seed: int | None = None) -> Plan:
    """One decision: maps (given, or fused from a world-frame point cloud), the threat belief,
    ATAVE, candidates, ranking, and the first control command — the Navigator's decision.

    Args:
        maps: a ready MultiMap with at least ``height`` and ``traversable`` (perception
            output); when it already has a ``phi`` layer and neither ``belief``, ``threats``
            nor ``context`` is given, that φ is used as is (ATAVE is skipped).
        cloud: ``(N, 3)`` world-frame LiDAR points, instead of ``maps``; fused into the
            Navigator's window for the mission (start–goal distance + 24 m, at least 100 m).
        pose: robot ``Pose2`` (or ``(x, y, yaw)``), world frame.
        goal_xy: goal ``(x, y)``, m (default: ``context.goal_xy``).
        belief: a :class:`~encomp.atave.ThreatBelief` or ``(nx, ny)`` probabilities on the
            maps' grid, used as given; or ``threats``: known threat positions ``[(x, y), ...]``
            / ``KnownThreat`` priors, whose prior is updated with the robot's view from
            ``pose`` (cells in sight hold no threat unless in ``detections_xy``), as the
            Navigator does.
        context: the mission (:class:`~encomp.types.MissionContext`): its start sizes the
            window, its known threats (with their range and eye height), bounds (geofence)
            and seed are used unless given here.
        config: the Navigator's settings (default ``NavigatorConfig()``).
        planner: a planner instance (keeps its roadmap warm across calls), a registry name,
            or None for ``config.planner``.
        ranker: the CQL critic (``learned.Critic``) or any ``planners.registry.Ranker``; None
            loads the shipped critic behind its gate for ``encomp`` when ``config.use_critic``.
        trajectory_xy: the previously planned path (ρ's trajectory); None: ρ = τ.
        detections_xy: ``(K, 2)`` the robot's own threat detections, world frame, m.
        bounds_m: the operating area ``(x_min, y_min, x_max, y_max)`` (geofence), m.
        time_budget_s: wall-time budget of the candidate generation (None: the config's).
        seed: seeds the planner's roadmap (default: ``context.seed``, else 0).

    Returns:
        a :class:`Plan`; conditions the loop must survive come back as ``status``.

    Raises:
        GoalError: with ``cloud``, ``goal_xy`` farther than ``config.maps.max_goal_distance_m``
            from the window's start; with ``maps``, ``goal_xy`` outside the maps' grid.
        ConfigError: a ``config`` that is not a NavigatorConfig, or a window with too many cells.
        InputError: a malformed ``pose``, ``goal_xy``, ``cloud`` (wrong shape, empty, no finite
            point), ``maps``, ``belief``/``threats``, ``context``, ``planner``, ``ranker``,
            ``current_command`` or ``time_budget_s``; the message names the argument.
        All before any work.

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
    cfg = config or NavigatorConfig()
    if not isinstance(cfg, NavigatorConfig):
        raise ConfigError(f"config must be a NavigatorConfig, got {type(cfg).__name__}")
    if context is not None and not isinstance(context, MissionContext):
        raise InputError(f"context must be a MissionContext, got {type(context).__name__}")
    if goal_xy is None and context is not None:
        goal_xy = context.goal_xy
    if pose is None or goal_xy is None:
        raise InputError(f"plan needs pose and goal_xy, got pose={pose!r}, goal_xy={goal_xy!r}")
    if not isinstance(pose, Pose2):
        try:
            pose = Pose2.from_array(pose)
        except (TypeError, ValueError, InputError):
            raise InputError(f"pose must be a Pose2 or (x, y[, yaw]), got {V.describe(pose)}") from None
    goal = V.as_float_array("goal_xy", goal_xy).ravel()
    if goal.shape != (2,) or not np.all(np.isfinite(goal)):
        raise InputError(f"goal_xy must be a finite (x, y), got {goal_xy!r}")
    _check_call_inputs(planner, ranker, current_command)
    if belief is not None and threats is not None:
        raise InputError("give either belief or threats, not both")
    if time_budget_s is not None and not (isinstance(time_budget_s, (int, float)) and 0 <= time_budget_s < math.inf):
        raise InputError(f"time_budget_s must be a finite time >= 0, s, got {time_budget_s!r}")
    det = np.zeros((0, 2)) if detections_xy is None else V.as_float_array("detections_xy", detections_xy)
    det = det.reshape(0, 2) if det.size == 0 else det
    if det.ndim != 2 or det.shape[1] != 2 or not np.all(np.isfinite(det)):
        raise InputError(f"detections_xy must be a finite (K, 2) array, m, got {V.describe(detections_xy)}")
    known = None
    if threats is not None:
        xy, known = _known_threats(threats, cfg)
    else:
        xy = context.known_threats_xy if context is not None else np.zeros((0, 2))
    if context is not None:
        ctx = replace(context, goal_xy=(float(goal[0]), float(goal[1])),
                      bounds_m=bounds_m if bounds_m is not None else context.bounds_m,
                      known_threats_xy=xy, **({} if threats is None else
                                              {"known_threats_range_m": np.zeros(0), "known_threats_eye_m": np.zeros(0)}))
    else:
        ctx = MissionContext((float(goal[0]), float(goal[1])), pose, bounds_m, xy, np.zeros(0), np.zeros(0),
                             math.inf, 0.1, 1.5, 0)
    if seed is None:
        seed = int(context.seed) if context is not None else 0
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be an int >= 0, got {seed!r}")

    mb = MapBuilder(cfg.maps)
    timings: dict[str, float] = {}
    msg = []
    t0 = time.perf_counter()
    if maps is None:
        if cloud is None:
            raise InputError("give maps or cloud (a world-frame point cloud)")
        pts = _check_cloud(cloud)
        mb.reset(ctx, known=known)
        mb.add_cloud(pts, pose)
        timings["perception_ms"] = (time.perf_counter() - t0) * 1e3
    else:
        if not isinstance(maps, MultiMap):
            raise InputError(f"maps must be a MultiMap, got {type(maps).__name__}")
        if not maps.grid.contains(goal):
            g = maps.grid
            x0, x1, y0, y1 = g.extent_m
            raise GoalError(f"goal_xy={_xy(goal)} is outside the map: x [{x0}, {x1}), y [{y0}, {y1}) m")
        mb.reset(ctx, known=known, maps=maps)
    given_phi = maps is not None and "phi" in maps and belief is None and threats is None and context is None
    if planner is None or isinstance(planner, str):
        from planners.registry import get

        planner = get(planner or cfg.planner, replace(cfg.planner_config(), seed=int(seed)))
    # encomp plans on φ plus the cover attraction, as in the Navigator
    cover_weight = cfg.cover_weight if getattr(planner, "name", "") == "encomp" else 0.0
    t0 = time.perf_counter()
    if given_phi:
        ares = None  # the caller's φ
        pmaps = mb.maps()
        if "tau" not in pmaps:
            pmaps = pmaps.with_layers(tau=np.nan_to_num(np.asarray(pmaps["phi"], dtype=np.float64)))
    else:
        if belief is not None:
            mb.set_belief(belief)
        pmaps, ares = mb.planning_maps(0.0, pose, det, trajectory_xy, cover_weight, update_belief=belief is None)
    timings["atave_ms"] = (time.perf_counter() - t0) * 1e3
    critic = ranker
    if critic is None and cfg.use_critic and getattr(planner, "name", "") == "encomp":
        critic, cmsg = default_critic(cfg.critic_tolerance)
        if cmsg:
            msg.append(cmsg)
    t0 = time.perf_counter()
    pr = planner.plan(pmaps, pose, goal_in_window(goal, pmaps.grid), ranker=critic, time_budget_s=time_budget_s)
    timings["planner_ms"] = (time.perf_counter() - t0) * 1e3
    timings.update({f"planner.{k}": v for k, v in pr.timings_ms.items()})
    if pr.message:
        msg.append(pr.message)
    t0 = time.perf_counter()
    path = np.asarray(pr.path_m, dtype=np.float64).reshape(-1, 2)
    if len(path) >= 2:
        # a fresh supervisor, as the Navigator starts a mission with: a reused CasADi solver keeps
        # its QP solver's warm start, and the command would depend on the call before (~70 ms)
        dec, tl, dens = supervised_command(SafetySupervisor(cfg.supervisor), pmaps, pose, path, current_command)
        cmd, src, vmax, wmax = dec.command, dec.source, dec.v_max_mps, dec.omega_max_radps
        if dec.reason:
            msg.append(f"control: {dec.reason}")
    else:
        tl, dens, _ = control_inputs(pmaps, pose, path)
        cmd, src = (0.0, 0.0), "stop"
        vmax = float(f_v(tl, dens, cfg.supervisor.limits))
        wmax = float(f_omega(tl, dens, cfg.supervisor.limits))
    timings["control_ms"] = (time.perf_counter() - t0) * 1e3
    ranked = "critic" if critic is not None and pr.planner == "encomp" else "phi-cost"
    return Plan(status=pr.status.value, planner=pr.planner, path_m=path, candidates=tuple(pr.candidates),
                scores=np.asarray(pr.scores), chosen=int(pr.chosen), ranked_by=ranked,
                command=(float(cmd[0]), float(cmd[1])), control_source=src, v_max_mps=float(vmax),
                omega_max_radps=float(wmax), threat_level=float(tl), obstacle_density=float(dens), maps=pmaps,
                atave=ares, timings_ms=timings, message="; ".join(msg))
