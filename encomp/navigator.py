"""The closed loop: :class:`Navigator` (pipeline layer).

Each control cycle (10 Hz in simulation)::

    localize (GTSAM iSAM2: odometry, GPS, keyframe ICP)  ->  perceive and fuse (LiDAR -> MultiMap)
    -> ATAVE (belief updated from the robot's own detections and its viewshed; τ, ρ, φ)
    -> candidates (planner from the registry) -> critic ranking -> MPC (DWA fallback)

The Navigator is thin: it composes public parts, each with its own config —
:class:`~encomp.localization.PoseTracker` (the navigation pose),
:class:`~encomp.navigation.MapBuilder` (fused maps, belief, planning maps),
:class:`~encomp.navigation.ReplanPolicy` (when to plan, which path to keep),
:class:`~encomp.navigation.Watchdog` (degrade and recover) — around the planner, the
critic and the :class:`~encomp.control.SafetySupervisor`.

Perception runs on every ``maps.perceive_every``-th scan; ATAVE and the planner run
every ``replan.replan_period_s`` (and at once when the tracked path is lost); the
supervisor (MPC + DWA) runs every cycle on the latest path. A stage that raises
never stops the robot's loop: the Navigator keeps tracking the last good path, or
brakes to a stop when there is none, and tries again on the next cycle (the
``mode`` of the returned action says which).

Works the same on a robot or logged data: it sees only odometry, GPS, LiDAR
(sensor frame), its own threat detections and the mission (goal, known threats).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from encomp import _validate as V
from encomp.control import SafetySupervisor, SupervisorConfig
from encomp.control.mpc import MpcConfig
from encomp.errors import ConfigError, InputError
from encomp.geometry import Pose2
from encomp.localization import PoseTracker, PoseTrackerConfig
from encomp.maps import MultiMap
from encomp.navigation import (MapBuilder, MapConfig, ReplanConfig, ReplanPolicy, Watchdog, WatchdogConfig,
                               default_critic, goal_in_window, planner_config_for, supervised_command)
from encomp.types import Action, MissionContext, Observation, PlanSnapshot

__all__ = ["NavigatorConfig", "Navigator"]

#: the planners' own obstacle inflation, m. Perception's ``traversable`` layer is already the
#: robot's configuration space (blocked cells grown by the robot radius); a second ring of
#: cells closed every gap between the trees on forest seed 3 at 65 s (GOAL_UNREACHABLE for 75 s)
PLANNER_INFLATION_M = 0.0
#: the parts of NavigatorConfig whose fields ``NavigatorConfig.with_overrides`` reaches by name
_PARTS = ("maps", "pose", "replan", "watchdog")


@dataclass(frozen=True)
class NavigatorConfig:
    """Settings of the closed loop.

    Attributes:
        planner: registry name (``encomp``, ``phi-grid``, ``cover-only``, ``shortest``).
        use_critic: rank ``encomp`` candidates with the shipped CQL critic (else by φ cost),
            among those within ``critic_tolerance`` of the cheapest (:class:`~encomp.navigation.GatedCritic`).
        cover_weight: ``encomp`` plans on φ + cover_weight·(distance-to-cover penalty), so hidden
            routes beside cover are cheaper (:func:`~encomp.navigation.with_cover_attraction`).
            On the bundled scenarios (20 seeds each) 0.1 gave forest cover 79.9 % at 1.24× the
            shortest length, 0.135 87.4 % at 1.27×, 0.15 89.9 % at 1.30×, 0.2 90.9 % at 1.35×
            with 2 timeouts.
        goal_tolerance_m: stop within this distance of the goal, by the estimate: well inside
            the mission's tolerance (1.5 m in the scenarios), since the estimate is off by ~0.5 m.
        planner_time_budget_s: wall-time budget of one candidate generation, s. None (default):
            no wall-clock cut, so the same seed gives the same run on any machine load (with a
            0.1 s budget two runs of forest seed 0 parted within 30 s on a loaded 2-core
            machine). On a robot set it (e.g. 0.1) and ``planner_budget_ms`` for the hard deadline.
        planner_budget_ms: a replan whose planner call takes longer is discarded (the previous
            path is kept); None = no budget.
        maps: fusion, belief and planning maps (:class:`~encomp.navigation.MapConfig`).
        pose: the navigation pose (:class:`~encomp.localization.PoseTrackerConfig`).
        replan: :class:`~encomp.navigation.ReplanConfig`.
        watchdog: :class:`~encomp.navigation.WatchdogConfig`.
        supervisor: MPC and DWA. The MPC's reference speed is 1.3 m/s (the controller's default
            is 1.0): f_v still caps it (0.7 m/s at threat 1, half that in dense clutter); at
            1.0 m/s the hidden forest routes (130–190 m of woods) did not fit the 200 s limit.
    """

    planner: str = "encomp"
    use_critic: bool = True
    critic_tolerance: float = 0.1
    cover_weight: float = 0.135
    goal_tolerance_m: float = 0.5
    planner_time_budget_s: float | None = None
    planner_budget_ms: float | None = None
    maps: MapConfig = field(default_factory=MapConfig)
    pose: PoseTrackerConfig = field(default_factory=PoseTrackerConfig)
    replan: ReplanConfig = field(default_factory=ReplanConfig)
    watchdog: WatchdogConfig = field(default_factory=WatchdogConfig)
    supervisor: SupervisorConfig = field(default_factory=lambda: SupervisorConfig(mpc=MpcConfig(v_nominal_mps=1.3)))

    def __post_init__(self) -> None:
        if not isinstance(self.planner, str) or not self.planner:
            raise ConfigError(f"NavigatorConfig.planner must be a planner name, got {self.planner!r}")
        V.check_fields(self, critic_tolerance=V.non_negative, cover_weight=(V.in_range, 0.0, 1.0),
                       goal_tolerance_m=V.positive)
        for name in ("planner_time_budget_s", "planner_budget_ms"):
            if getattr(self, name) is not None:
                V.positive("NavigatorConfig", name, getattr(self, name))
        for name, kind in (("maps", MapConfig), ("pose", PoseTrackerConfig), ("replan", ReplanConfig),
                           ("watchdog", WatchdogConfig), ("supervisor", SupervisorConfig)):
            if not isinstance(getattr(self, name), kind):
                raise ConfigError(f"NavigatorConfig.{name} must be a {kind.__name__}, got {getattr(self, name)!r}")

    def with_overrides(self, **overrides) -> "NavigatorConfig":
        """A copy with fields replaced by name: a field of this config, or a field of exactly one
        of its parts (``maps``, ``pose``, ``replan``, ``watchdog``), e.g.
        ``with_overrides(planner="phi-grid", perceive_every=1, replan_period_s=0.5)``.

        Raises:
            ConfigError: a name that is no field of this config or of its parts (or of several).
        """
        top, parts = {}, {}
        for name, value in overrides.items():
            if name in self.__dataclass_fields__:
                top[name] = value
                continue
            owners = [p for p in _PARTS if name in getattr(self, p).__dataclass_fields__]
            if len(owners) != 1:
                raise ConfigError(f"NavigatorConfig has no setting {name!r} (its fields: "
                                  f"{', '.join(self.__dataclass_fields__)}; or a field of {', '.join(_PARTS)})")
            parts.setdefault(owners[0], {})[name] = value
        for part, kw in parts.items():
            top[part] = replace(top.get(part, getattr(self, part)), **kw)
        return replace(self, **top)

    def planner_config(self):
        """The ``planners.registry.PlannerConfig`` the Navigator's planner is built with: the
        candidate time budget (none by default) and no second obstacle inflation."""
        pc = planner_config_for(0.5)
        budget_s = self.planner_time_budget_s
        return replace(pc, candidates=replace(
            pc.candidates, time_budget_s=1e9 if budget_s is None else float(budget_s),  # 1e9 s: no cut
            cost=replace(pc.candidates.cost, robot_radius_m=PLANNER_INFLATION_M)))


class Navigator:
    """Closed-loop covert navigation; implements the evaluation harness's policy protocol.

    Example (in the simulator; on a robot, call :meth:`reset` and then :meth:`act` each cycle)::

        >>> from encomp import Navigator
        >>> from encomp.evaluation import run_episode
        >>> from encomp.sim import load_scenario
        >>> rec = run_episode(load_scenario("urban"), Navigator(planner="encomp"), seed=0)  # doctest: +SKIP
    """

    def __init__(self, config: NavigatorConfig | None = None, planner: str | None = None, critic=None, **overrides):
        """``overrides``: settings by name (:meth:`NavigatorConfig.with_overrides`); ``critic``:
        a ranker for ``encomp`` (None: the shipped critic when ``use_critic``)."""
        cfg = config or NavigatorConfig()
        if not isinstance(cfg, NavigatorConfig):
            raise ConfigError(f"config must be a NavigatorConfig, got {type(cfg).__name__}")
        if planner is not None:
            overrides["planner"] = planner
        self.config = cfg.with_overrides(**overrides) if overrides else cfg
        from planners.registry import get as get_planner

        self._get_planner = get_planner
        self._planner_config = self.config.planner_config()
        self._planner = get_planner(self.config.planner, self._planner_config)  # validates the name
        self.name = self.config.planner
        self._critic = critic
        self._critic_loaded = critic is not None
        self.pose_tracker = PoseTracker(self.config.pose, on_error=self._error)
        self.map_builder = MapBuilder(self.config.maps)
        self.replan = ReplanPolicy(self.config.replan)
        self.watchdog = Watchdog(self.config.watchdog)

    # ------------------------------------------------------------------ setup
    def _critic_or_none(self):
        if self.config.planner != "encomp" or not self.config.use_critic:
            return None
        if not self._critic_loaded:  # no shipped critic: rank by φ cost, say so in critic_error
            self._critic_loaded = True
            self._critic, self.critic_error = default_critic(self.config.critic_tolerance)
        return self._critic

    def reset(self, context: MissionContext) -> None:
        """Start a mission (see :class:`~encomp.types.MissionContext`); its ``seed`` seeds every
        random draw of the episode (the planner's roadmap).

        Raises:
            InputError: ``context`` is not a MissionContext.
            GoalError: the goal is farther than ``maps.max_goal_distance_m`` from the start.
        """
        if not isinstance(context, MissionContext):
            raise InputError(f"context must be a MissionContext, got {type(context).__name__}")
        cfg = self.config
        self.ctx = context
        self.goal = np.asarray(context.goal_xy, dtype=np.float64)
        start = context.start
        self.map_builder.reset(context)
        self.pose_tracker.reset(start, context.dt_s)
        self.replan.reset(start.xy)
        self.watchdog.reset(2 * cfg.maps.perceive_every * float(context.dt_s))
        self.supervisor = SafetySupervisor(cfg.supervisor)
        # the episode's seed draws the planner's roadmap: same seed, same run
        self._planner = self._get_planner(cfg.planner, replace(self._planner_config, seed=int(context.seed)))
        self.critic = self._critic_or_none()
        self.path = np.zeros((0, 2))
        self.path_t = -math.inf
        self.cmd = (0.0, 0.0)
        self.maps: MultiMap | None = None
        self.atave_result = None
        self.last_plan = None
        self.last_error: str | None = None
        self.n_errors = 0
        self.n_planner_timeouts = 0
        self._over_budget = None

    # ------------------------------------------------------------------ state of the parts
    @property
    def est(self) -> Pose2:
        """The navigation pose (:attr:`PoseTracker.pose <encomp.localization.PoseTracker>`)."""
        return self.pose_tracker.pose

    @property
    def loc_est(self) -> Pose2:
        """The localizer's own estimate."""
        return self.pose_tracker.estimate

    @property
    def localizer(self):
        return self.pose_tracker.localizer

    @property
    def fused(self):
        """The fused map (:attr:`MapBuilder.fused <encomp.navigation.MapBuilder>`)."""
        return self.map_builder.fused

    @property
    def belief(self):
        return self.map_builder.belief

    @property
    def n_degraded(self) -> int:
        return self.watchdog.n_degraded

    @property
    def n_watchdog_stops(self) -> int:
        return self.watchdog.n_stops

    @property
    def n_map_clears(self) -> int:
        return self.watchdog.n_clears

    @property
    def n_stuck(self) -> int:
        return self.replan.n_stuck

    @property
    def n_scan_matches(self) -> int:
        return self.pose_tracker.n_scan_matches

    # ------------------------------------------------------------------ the cycle
    def act(self, obs: Observation) -> Action:
        """One control cycle: the command for ``obs``. A stage that fails never stops the loop (see
        the module docstring); only an ``obs`` that is not an Observation raises (InputError)."""
        if not isinstance(obs, Observation):
            raise InputError(f"obs must be an Observation, got {type(obs).__name__}")
        timings: dict[str, float] = {}
        mode = "track"
        plan_snap = None
        t_cycle = time.perf_counter()
        try:
            t0 = time.perf_counter()
            self.pose_tracker.update(obs)
            timings["localize_ms"] = (time.perf_counter() - t0) * 1e3
        except Exception as exc:  # dead-reckon on odometry alone
            self._error("localize", exc)
            self.pose_tracker.hold(obs.odom.pose)
        est = self.est
        if float(np.hypot(*(self.goal - est.xy))) <= self.config.goal_tolerance_m:
            self.cmd = (0.0, 0.0)
            return Action(0.0, 0.0, "stop", est, timings)
        if obs.scan is not None and self.map_builder.scan_due(obs.t_s):
            try:
                t0 = time.perf_counter()
                self.map_builder.observe(obs, est)
                timings["perception_ms"] = (time.perf_counter() - t0) * 1e3
            except Exception as exc:
                self._error("perception", exc)
        stuck = self.replan.stuck(obs.t_s, est.xy)
        if self.replan.due(obs.t_s, len(self.path) >= 2, stuck):
            try:
                if self._plan(obs, timings, stuck) is not False:
                    mode = "replan"
                    plan_snap = self._snapshot(obs.t_s)
            except Exception as exc:
                self._error("plan", exc)
                self.replan.planned(obs.t_s)  # back off one period
        try:
            t0 = time.perf_counter()
            cmd, source = self._control()
            timings["control_ms"] = (time.perf_counter() - t0) * 1e3
            mode = source if mode != "replan" else mode
        except Exception as exc:
            self._error("control", exc)
            cmd, mode = (max(0.0, self.cmd[0] - 0.1), 0.0), "error"
        cmd, mode, clear = self.watchdog.filter(cmd, mode, obs.t_s, self.map_builder.last_scan_t, self.path_t,
                                                len(self.path) >= 2)
        if clear:
            self.map_builder.clear()
        self.cmd = (float(cmd[0]), float(cmd[1]))
        timings["cycle_ms"] = (time.perf_counter() - t_cycle) * 1e3
        return Action(self.cmd[0], self.cmd[1], mode, est, timings, plan_snap)

    def _plan(self, obs: Observation, timings: dict, stuck: bool = False) -> bool:
        cw = self.config.cover_weight if self.config.planner == "encomp" else 0.0
        traj = self.path if len(self.path) else None
        maps, res = self.map_builder.planning_maps(obs.t_s, self.est, obs.detections_xy, traj, cw, timings)
        t0 = time.perf_counter()
        if self._over_budget is not None and self._over_budget(obs.t_s):
            return self._planner_timeout(obs, maps, res)  # injected: the call is skipped, its result too late
        pr = self._planner.plan(maps, self.est, goal_in_window(self.goal, maps.grid), ranker=self.critic)
        timings["planner_ms"] = (time.perf_counter() - t0) * 1e3
        if self.config.planner_budget_ms is not None and timings["planner_ms"] > self.config.planner_budget_ms:
            return self._planner_timeout(obs, maps, res)
        for k, v in pr.timings_ms.items():
            timings[f"planner.{k}"] = v
        self.maps, self.atave_result, self.last_plan = maps, res, pr
        if pr.status.has_path and len(pr.path_m) >= 2 and (stuck or not self._keep_current(maps, pr.path_m)):
            self.path = np.asarray(pr.path_m, dtype=np.float64)
        if pr.status.has_path and len(pr.path_m) >= 2:  # a fresh plan confirmed a path (kept or new): not stale
            self.path_t = obs.t_s
        self.replan.planned(obs.t_s)
        return True

    def _keep_current(self, maps: MultiMap, new_path) -> bool:
        from planners.registry import path_costs

        cost = self._planner_config.cost
        return self.replan.keep_current(self.path, self.est.xy, new_path,
                                        lambda paths: [c.cost for c in path_costs(maps, paths, cost)])

    def _planner_timeout(self, obs: Observation, maps: MultiMap, res) -> bool:
        """Over budget: fresh maps for the supervisor, the previous path kept (stop when none)."""
        self.n_planner_timeouts += 1
        self.maps, self.atave_result = maps, res
        self.replan.planned(obs.t_s)
        return False

    def _control(self) -> tuple[tuple[float, float], str]:
        if self.maps is None or len(self.path) < 2:
            return (0.0, 0.0), "stop"
        dec, _, _ = supervised_command(self.supervisor, self.maps, self.est, self.path, self.cmd)
        return dec.command, dec.source

    def install_fault_hooks(self, mpc_wrapper=None, planner_over_budget=None) -> None:
        """Fault injection (:mod:`encomp.evaluation.faults`) for the current episode; call after :meth:`reset`.

        Args:
            mpc_wrapper: ``mpc -> mpc-like``; this episode's supervisor solves through the wrapper.
            planner_over_budget: ``t_s -> bool``; True declares that replan over its time budget.
        """
        if mpc_wrapper is not None:  # a fresh supervisor: a shared (cached) one is never mutated
            self.supervisor = SafetySupervisor(self.supervisor.config, mpc=mpc_wrapper(self.supervisor.mpc))
        if planner_over_budget is not None:
            self._over_budget = planner_over_budget

    def _error(self, stage: str, exc: Exception) -> None:
        self.n_errors += 1
        self.last_error = f"{stage}: {type(exc).__name__}: {exc}"

    def _snapshot(self, t_s: float) -> PlanSnapshot:
        pr = self.last_plan
        g = self.maps.grid
        maps = {k: np.asarray(self.maps[k])[::2, ::2] for k in ("phi", "phi_atave", "belief", "cover", "height") if k in self.maps}
        return PlanSnapshot(t_s, self.path.copy(), tuple(np.asarray(c.points_m) for c in pr.candidates),
                            maps, (g.x_min_m, g.y_min_m), 2 * g.resolution_m)
