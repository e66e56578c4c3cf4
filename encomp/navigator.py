"""The closed loop: :class:`Navigator` (top layer).

Each control cycle (10 Hz in simulation)::

    localize (GTSAM iSAM2: odometry, GPS)  ->  perceive and fuse (LiDAR -> MultiMap)
    -> ATAVE (belief updated from the robot's own detections and its viewshed; τ, ρ, φ)
    -> candidates (planner from the registry) -> critic ranking -> MPC (DWA fallback)

Perception runs on every ``perceive_every``-th scan; ATAVE and the planner run
every ``replan_period_s`` (and at once when the tracked path is lost); the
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
from encomp.atave import AtaveConfig, KnownThreat, ThreatBelief, ThreatBeliefConfig, ThreatObservation, viewshed
from encomp.control import SafetySupervisor, SupervisorConfig
from encomp.control.mpc import MpcConfig
from encomp.control.path import ReferencePath
from encomp.errors import ConfigError, GoalError, InputError
from encomp.evaluation.runner import Action, MissionContext, Observation, PlanSnapshot
from encomp.geometry import Pose2, wrap_angle
from encomp.localization import Localizer, LocalizerConfig
from encomp.localization.scan_match import ScanMatchConfig, keyframe_points, match_keyframes
from encomp.maps import MultiMap
from encomp.perception import FusedMap, PerceptionConfig
from encomp.pipeline import (default_critic, planner_config_for, supervised_command, threat_layers,
                             with_cover_attraction, with_geofence, with_predicted_unknown)

__all__ = ["NavigatorConfig", "Navigator", "mission_fused_map"]


@dataclass(frozen=True)
class NavigatorConfig:
    """Settings of the closed loop.

    Attributes:
        planner: registry name (``encomp``, ``phi-grid``, ``cover-only``, ``shortest``).
        use_critic: rank ``encomp`` candidates with the shipped CQL critic (else by φ cost),
            among those within ``critic_tolerance`` of the cheapest (:class:`~encomp.pipeline.GatedCritic`).
        replan_period_s: ATAVE + planning period.
        perceive_every: fuse every N-th scan (default 2: 5 Hz maps from the 10 Hz LiDAR, the
            compute the 2-core evaluation machine affords; 1 = every scan).
        map_size_m: fused window edge; None = sized to hold start and goal (+ margin).
        map_resolution_m: fused map cell size.
        threat_prior_sigma_m: position uncertainty of the known threats' prior.
        goal_tolerance_m: stop within this distance of the goal (by the estimate).
        cruise_speed_mps: speed the critic assumes when turning paths into actions.
    """

    planner: str = "encomp"
    use_critic: bool = True
    critic_tolerance: float = 0.1
    replan_period_s: float = 1.0
    perceive_every: int = 2
    map_size_m: float | None = None
    map_resolution_m: float = 0.5
    #: a mission whose goal lies farther than this from the start (m) is a GoalError at
    #: ``reset``: the fused window is sized from that distance (:func:`mission_fused_map`)
    max_goal_distance_m: float = 500.0
    threat_prior_sigma_m: float = 1.5
    #: stop within this distance of the goal, by the estimate: well inside the mission's
    #: tolerance (1.5 m in the scenarios), since the estimate itself is off by ~0.5–1 m
    goal_tolerance_m: float = 0.5
    cruise_speed_mps: float = 1.0
    seen_range_m: float = 40.0
    #: φ assumed on never-observed cells (the planner's ``CostConfig.unknown_phi``) when
    #: ``predict_unknown`` is off
    unknown_phi: float = 0.5
    #: price never-observed cells by ATAVE's prediction from the known occluders,
    #: ``max(unknown_phi_floor, φ)`` (:func:`~encomp.pipeline.with_predicted_unknown`)
    predict_unknown: bool = True
    unknown_phi_floor: float = 0.2
    #: cells outside the mission's area (``MissionContext.bounds_m``) are not traversable
    #: (:func:`~encomp.pipeline.with_geofence`): unseen, they looked hidden and free
    geofence: bool = True
    #: keep the tracked path unless a new plan is cheaper by this fraction (replan hysteresis)
    switch_margin: float = 0.1
    #: ... and drop it when the robot is farther than this from it, m
    switch_off_path_m: float = 2.0
    #: LiDAR scan matching (ICP against the last keyframe) every this many s; 0 disables
    scan_match_period_s: float = 1.0
    #: the keyframe matching (:class:`~encomp.localization.scan_match.ScanMatchConfig`:
    #: generalized ICP on the points above the local ground; see that module)
    scan_match: ScanMatchConfig = field(default_factory=ScanMatchConfig)
    #: the navigation pose dead-reckons odometry corrected with the localizer's calibration
    #: estimate (:meth:`Navigator._odom_delta`), not the raw odometry
    calibrated_nav_odometry: bool = True
    #: relative-pose factor sigmas (x m, y m, yaw rad) of an accepted match. Session 6 on the
    #: route drives (``encomp loc-eval --scenarios``): generalized ICP on the points above the
    #: local ground is off by 1.1–2.9 cm RMS in x and 0.02–0.06° in yaw per 1 m step, and reads
    #: +0.4 to +0.7 % long; the sigmas sit at about the RMS error plus that bias
    scan_match_sigmas: tuple[float, float, float] = (0.02, 0.02, 0.001)
    #: time constants (xy s, yaw s) of the pull of the navigation pose (odometry + ICP yaw)
    #: towards the localizer's estimate (:meth:`Navigator._nav_pose`); (0, 0) = use the
    #: localizer's estimate as is
    nav_pose_tau_s: tuple[float, float] = (10.0, 20.0)
    #: no progress of stuck_distance_m within stuck_time_s: drop the tracked path for a fresh plan
    stuck_time_s: float = 5.0
    stuck_distance_m: float = 0.5
    #: ``encomp`` plans on φ + cover_weight·(distance-to-cover penalty): hidden routes beside
    #: cover are cheaper (:func:`~encomp.pipeline.with_cover_attraction`). Measured on the
    #: session-4 Navigator, 20 seeds per scenario: 0.1 gave forest cover 79.9 % at 1.24× the
    #: shortest length, 0.15 gave 89.9 % at 1.30× (urban/mixed 98.0/96.5 %, 60/60 successes),
    #: 0.2 gave 90.9 % at 1.35× with 2 forest timeouts. Session 5 (20-seed `shortest`:
    #: 102.7/110.0/111.9 m): 0.15 is 1.305× on the forest; 0.135 gives forest cover 87.4 %
    #: at 1.27×, urban/mixed 96.7/94.5 %, 60/60 successes
    cover_weight: float = 0.135
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    # a cost field for the planner (rho_reading="field"), and vantage points that gather a
    # known threat's prior mass (vantage_radius_m ≈ the prior's 1.3 σ); see the issue note
    atave: AtaveConfig = field(default_factory=lambda: AtaveConfig(rho_reading="field", vantage_radius_m=2.0))
    belief: ThreatBeliefConfig = field(default_factory=ThreatBeliefConfig)
    localization: LocalizerConfig = field(default_factory=LocalizerConfig)
    #: the MPC's reference speed is 1.3 m/s (the controller's default is 1.0): f_v still caps
    #: it (0.7 m/s at threat 1, half that in dense clutter); at 1.0 m/s the hidden forest
    #: routes (130–190 m of woods) did not fit the 200 s mission limit
    supervisor: SupervisorConfig = field(default_factory=lambda: SupervisorConfig(mpc=MpcConfig(v_nominal_mps=1.3)))
    #: safe degradation (a watchdog on the commands): slow to ``degraded_speed_mps`` (same
    #: curvature) when no scan was fused for ``scan_timeout_s`` (at least two perception
    #: periods) or the tracked path is older than ``path_stale_s``; stop when no scan was
    #: fused for ``scan_stop_s`` (never drive blind, also before the first scan)
    scan_timeout_s: float = 0.5
    scan_stop_s: float = 3.0
    path_stale_s: float = 3.0
    degraded_speed_mps: float = 0.5
    #: a replan whose planner call takes longer is discarded (the previous path is kept); None = no budget
    planner_budget_ms: float | None = None
    #: wall-time budget of one candidate generation (``CandidateConfig.time_budget_s``), s.
    #: None (default) = no wall-clock cut: searches stop at K candidates or ``max_searches``,
    #: so the same seed gives the same run on any machine and load (measured: with the 0.1 s
    #: budget two runs of forest seed 0 parted within 30 s on a loaded 2-core machine). On a
    #: robot set it (e.g. 0.1) and use ``planner_budget_ms`` for the hard deadline.
    planner_time_budget_s: float | None = None
    #: the planners' own obstacle inflation (``CostConfig.robot_radius_m``), m. Perception's
    #: ``traversable`` layer is already the robot's configuration space (blocked cells grown
    #: by ``TraversabilityConfig.robot_radius_m``); the planners' default 0.33 m grew every
    #: obstacle by a second ring of cells. Measured: on forest seed 3 at 65 s that closed
    #: every gap between the robot and the goal (GOAL_UNREACHABLE for 75 s), while the
    #: once-inflated map connected them.
    planner_inflation_m: float = 0.0
    #: recovery: when the command stayed below 0.05 m/s this long away from the goal, the fused
    #: map is cleared and rebuilt from new scans (measured: after a 60 s GPS outage on urban the
    #: map held a phantom wall 2 m off the true one, across the robot's lane, for good)
    stuck_clear_s: float = 8.0

    def __post_init__(self) -> None:
        V.check_fields(self, replan_period_s=V.positive, perceive_every=V.positive_int, map_resolution_m=V.positive,
                       max_goal_distance_m=V.positive,
                       threat_prior_sigma_m=V.positive, goal_tolerance_m=V.positive, cruise_speed_mps=V.positive,
                       seen_range_m=V.positive, unknown_phi=(V.in_range, 0.0, 1.0),
                       unknown_phi_floor=(V.in_range, 0.0, 1.0),
                       switch_margin=V.non_negative, switch_off_path_m=V.positive,
                       stuck_time_s=V.positive, stuck_distance_m=V.positive, scan_match_period_s=V.non_negative,
                       cover_weight=(V.in_range, 0.0, 1.0), planner_inflation_m=V.non_negative)
        V.check_fields(self, scan_timeout_s=V.positive, scan_stop_s=V.positive, path_stale_s=V.positive,
                       degraded_speed_mps=V.non_negative, stuck_clear_s=V.positive)
        if self.planner_budget_ms is not None:
            V.positive("NavigatorConfig", "planner_budget_ms", self.planner_budget_ms)
        taus = tuple(self.nav_pose_tau_s)
        if len(taus) != 2 or not all(isinstance(t, (int, float)) and math.isfinite(t) and t >= 0 for t in taus):
            raise ConfigError(f"NavigatorConfig.nav_pose_tau_s must be two finite times >= 0 (s), got {self.nav_pose_tau_s!r}")
        if self.planner_time_budget_s is not None:
            V.positive("NavigatorConfig", "planner_time_budget_s", self.planner_time_budget_s)
        if self.map_size_m is not None:
            V.positive("NavigatorConfig", "map_size_m", self.map_size_m)
        if not isinstance(self.planner, str) or not self.planner:
            raise ConfigError(f"NavigatorConfig.planner must be a planner name, got {self.planner!r}")


def mission_fused_map(config: NavigatorConfig, start_xy, goal_xy) -> FusedMap:
    """The Navigator's empty fused map for a mission: ``config.map_size_m`` square (default:
    the start–goal distance + 24 m, at least 100 m) at ``map_resolution_m``, centred between
    ``start_xy`` and ``goal_xy`` (world frame, m), re-centred once the robot is within 4 m of
    its edge."""
    start, goal = np.asarray(start_xy, dtype=np.float64), np.asarray(goal_xy, dtype=np.float64)
    size = config.map_size_m
    if size is None:
        size = max(100.0, float(np.hypot(*(goal - start))) + 24.0)
    return FusedMap(size, config.map_resolution_m, config.perception, recenter_m=0.5 * size - 4.0,
                    center_xy_m=tuple(0.5 * (start + goal)))


def _check_context(ctx, cfg: NavigatorConfig) -> None:
    """Raise InputError / GoalError on a MissionContext the Navigator cannot start from."""
    if not isinstance(ctx, MissionContext):
        raise InputError(f"context must be a MissionContext, got {type(ctx).__name__}")
    if not isinstance(ctx.start, Pose2):
        raise InputError(f"context.start must be a Pose2, got {V.describe(ctx.start)}")
    goal = V.as_float_array("context.goal_xy", ctx.goal_xy).ravel()
    if goal.shape != (2,) or not np.all(np.isfinite(goal)):
        raise InputError(f"context.goal_xy must be a finite (x, y), m, got {V.describe(ctx.goal_xy)}")
    d = float(np.hypot(*(goal - ctx.start.xy)))
    if d > cfg.max_goal_distance_m:
        raise GoalError(f"context.goal_xy=({goal[0]:.6g}, {goal[1]:.6g}) is {d:.6g} m from the start, beyond "
                        f"NavigatorConfig.max_goal_distance_m={cfg.max_goal_distance_m:g} m (the map window is sized from it)")
    xy = V.as_float_array("context.known_threats_xy", ctx.known_threats_xy)
    xy = xy.reshape(0, 2) if xy.size == 0 else xy
    if xy.ndim != 2 or xy.shape[1] != 2 or not np.all(np.isfinite(xy)):
        raise InputError(f"context.known_threats_xy must be a finite (M, 2) array, m, got shape {xy.shape}")
    for name, lo in (("known_threats_range_m", "> 0"), ("known_threats_eye_m", ">= 0")):
        a = V.as_float_array(f"context.{name}", getattr(ctx, name))
        bad = a.ndim > 1 or (np.any(a <= 0) if lo == "> 0" else np.any(a < 0))
        a = a.ravel()
        if bad or (len(a) and (len(a) != len(xy) or not np.all(np.isfinite(a)))):
            raise InputError(f"context.{name} must be {len(xy)} finite values {lo}, got {V.describe(getattr(ctx, name))}")
    if not V.finite_scalar("context.dt_s", ctx.dt_s) > 0:
        raise InputError(f"context.dt_s must be a time step > 0, s, got {ctx.dt_s!r}")
    if ctx.bounds_m is not None:
        b = V.as_float_array("context.bounds_m", ctx.bounds_m).ravel()
        if b.shape != (4,) or not np.all(np.isfinite(b)) or b[2] <= b[0] or b[3] <= b[1]:
            raise InputError(f"context.bounds_m must be finite (x_min, y_min, x_max, y_max) with x_min < x_max "
                             f"and y_min < y_max, got {V.describe(ctx.bounds_m)}")


class Navigator:
    """Closed-loop covert navigation; implements the evaluation harness's policy protocol.

    Example::

        from encomp import Navigator
        from encomp.evaluation import run_episode
        from encomp.sim import load_scenario
        rec = run_episode(load_scenario("urban"), Navigator(planner="encomp"), seed=0)
        print(rec.metrics)
    """

    def __init__(self, config: NavigatorConfig | None = None, planner: str | None = None, critic=None, **overrides):
        cfg = config or NavigatorConfig()
        if not isinstance(cfg, NavigatorConfig):
            raise ConfigError(f"config must be a NavigatorConfig, got {type(cfg).__name__}")
        if planner is not None:
            overrides["planner"] = planner
        unknown = sorted(set(overrides) - set(NavigatorConfig.__dataclass_fields__))
        if unknown:
            raise ConfigError(f"Navigator got unknown NavigatorConfig field(s) {unknown}")
        self.config = replace(cfg, **overrides) if overrides else cfg
        from planners.registry import get as get_planner

        self._get_planner = get_planner
        pc = planner_config_for(self.config.unknown_phi)
        budget_s = self.config.planner_time_budget_s
        self._planner_config = replace(pc, candidates=replace(
            pc.candidates, time_budget_s=1e9 if budget_s is None else float(budget_s),  # 1e9 s: no cut
            cost=replace(pc.candidates.cost, robot_radius_m=float(self.config.planner_inflation_m))))
        self._planner = get_planner(self.config.planner, self._planner_config)  # validates the name
        self.name = self.config.planner
        self._critic = critic
        self._critic_loaded = critic is not None

    # ------------------------------------------------------------------ setup
    def _critic_or_none(self):
        if self.config.planner != "encomp" or not self.config.use_critic:
            return None
        if not self._critic_loaded:  # no shipped critic: rank by φ cost, say so in critic_error
            self._critic_loaded = True
            self._critic, self.critic_error = default_critic(self.config.critic_tolerance)
        return self._critic

    def reset(self, context: MissionContext) -> None:
        """Start a mission: an empty fused map sized for ``context`` (see :func:`mission_fused_map`),
        the localizer at ``context.start``, the threat prior from the known threats.

        Raises:
            GoalError: ``context.goal_xy`` farther than ``max_goal_distance_m`` from the start.
            InputError: a malformed ``context`` (not a MissionContext, a goal or start that is
                not finite, threats not ``(M, 2)`` finite with ``(M,)`` positive ranges and
                non-negative eye heights, ``dt_s`` not a positive time, malformed ``bounds_m``);
                nothing is reset.
        """
        cfg = self.config
        _check_context(context, cfg)
        self.ctx = context
        self.goal = np.asarray(context.goal_xy, dtype=np.float64)
        start = context.start
        self.fused = mission_fused_map(cfg, start.xy, self.goal)
        self.localizer = Localizer(cfg.localization)
        self.localizer.initialize(0.0, start)
        self.est = start
        self.loc_est = start
        self._nav_t = -math.inf
        known = [KnownThreat(tuple(xy), sigma_m=cfg.threat_prior_sigma_m) for xy in context.known_threats_xy]
        self.known = known
        self.belief = ThreatBelief.from_prior(self.fused.grid, known, cfg.belief)
        if len(context.known_threats_range_m):  # the threats' sensing range and eye height, when told
            self._atave = replace(cfg.atave, max_range_m=float(np.max(context.known_threats_range_m)),
                                  eye_height_m=float(np.mean(context.known_threats_eye_m)))
        else:
            self._atave = cfg.atave
        self.supervisor = SafetySupervisor(cfg.supervisor)
        self._planner = self._get_planner(cfg.planner, self._planner_config)
        self.critic = self._critic_or_none()
        self.path = np.zeros((0, 2))
        self.last_plan_t = -math.inf
        self.last_belief_t = 0.0
        self.cmd = (0.0, 0.0)
        self.k = 0
        self._anchor = (-math.inf, start.xy.copy())  # (t_s, xy): where the robot was when it last made progress
        self.n_stuck = 0
        self._keyframe = (-math.inf, -1, None, start)  # (t_s, pose index, sensor points, estimate)
        self.n_scan_matches = 0
        self.maps: MultiMap | None = None
        self._maps_cache = None  # ((fused map, n_scans, goal), its MultiMap): see _fused_maps
        self.atave_result = None
        self.last_error: str | None = None
        self.n_errors = 0
        self._dt_s = float(context.dt_s)
        self.last_scan_t = -math.inf
        self.path_t = -math.inf
        self._over_budget = None
        self.n_planner_timeouts = self.n_degraded = self.n_watchdog_stops = self.n_map_clears = 0
        self._slow_since: float | None = None

    # ------------------------------------------------------------------ stages
    def _localize(self, obs: Observation) -> None:
        if obs.t_s > 0:
            self.localizer.add_odometry(obs.t_s, obs.odom.delta)
        icp = None
        keyframe = obs.scan is not None and self.config.scan_match_period_s > 0 \
            and obs.t_s - self._keyframe[0] >= self.config.scan_match_period_s - 1e-9
        if keyframe:
            icp = self._scan_match(obs)
        if obs.gps.available:
            self.localizer.add_gps(obs.gps.xy_m, obs.gps.sigma_m)
        self.loc_est = self.localizer.update().pose
        self.est = self._nav_pose(obs, self.loc_est, icp)
        if keyframe:  # the keyframe's pose is this step's navigation pose
            self._keyframe = self._keyframe[:3] + (self.est,)

    def _nav_pose(self, obs: Observation, loc: Pose2, icp) -> Pose2:
        """The navigation pose: dead reckoning (odometry, with the ICP yaw at keyframes) pulled
        towards the localizer's estimate ``loc`` with time constants ``nav_pose_tau_s``.

        The fixed-lag smoother's current pose jumps with each GPS fix (σ 2 m): measured on
        forest seed 1, its yaw swung by 2–4° within 1–3 s while ICP's relative yaw was right
        to 0.25°, and every scan fused with it was smeared sideways (3° at 30 m is 1.6 m of
        phantom obstacle). The map, the planner and the controller need a pose that is
        smooth first and right on average second: high frequencies from odometry and ICP,
        low frequencies from the localizer."""
        tau_xy, tau_yaw = self.config.nav_pose_tau_s
        if tau_xy <= 0 or obs.t_s <= 0 or not math.isfinite(self._nav_t):
            self._nav_t = obs.t_s
            return loc
        dt = max(0.0, obs.t_s - self._nav_t)
        self._nav_t = obs.t_s
        p = self.est.compose(self._odom_delta(obs, dt))
        yaw = p.yaw_rad
        if icp is not None:
            kf_pose, delta = icp
            yaw = kf_pose.compose(delta).yaw_rad
        a_xy, a_yaw = min(1.0, dt / tau_xy), min(1.0, dt / max(tau_yaw, 1e-9))
        dyaw = float(wrap_angle(loc.yaw_rad - yaw))
        return Pose2(p.x_m + a_xy * (loc.x_m - p.x_m), p.y_m + a_xy * (loc.y_m - p.y_m), yaw + a_yaw * dyaw)

    def _odom_delta(self, obs: Observation, dt_s: float) -> Pose2:
        """This step's odometry increment, corrected with the localizer's calibration estimate
        (``calibrated_nav_odometry``). Raw, a yaw-rate scale error of a few % (the simulator
        draws σ 2 %; forest seed 13: 6 %) turns the dead-reckoned yaw by up to 3° between two
        1 s keyframes in a turn, and every scan fused meanwhile is smeared by it."""
        if not self.config.calibrated_nav_odometry:
            return obs.odom.delta
        return self.localizer.calibration().apply(obs.odom.delta, dt_s)

    def _scan_match(self, obs: Observation):
        """LiDAR odometry: ICP of this scan against the last keyframe, as a relative-pose factor.

        GPS (σ 2 m) observes heading only through the track, so between fixes the heading
        drifts with the gyro bias (measured: 3–9° within 40 s on ``mixed``), and every fused
        scan is smeared by it (3° at 30 m is 1.6 m). One match per ``scan_match_period_s``
        (:func:`~encomp.localization.scan_match.match_keyframes`) gives the relative yaw to
        0.02–0.06° and the translation to 1–3 cm per 1 m step (session 6, route drives).
        Returns ``(keyframe pose, delta)`` of an accepted match, else None."""
        try:
            pts = keyframe_points(obs.scan.points_sensor, self.config.scan_match)
        except Exception as exc:  # a bad scan never stops localization
            self._error("scan_match", exc)
            return None
        k_now = self.localizer.index
        t_prev, k_prev, pts_prev, est_prev = self._keyframe
        self._keyframe = (obs.t_s, k_now, pts, self.est)  # pose replaced after this step's update
        if pts_prev is None or k_prev < self.localizer.first_live_index:
            return None
        # the odometry-propagated guess of the current pose in the keyframe's frame
        dt = obs.t_s - self._nav_t if math.isfinite(self._nav_t) else self._dt_s
        cur = self.est.compose(self._odom_delta(obs, dt)) if obs.t_s > 0 else self.est
        init = est_prev.inverse().compose(cur)
        try:
            r = match_keyframes(pts, pts_prev, init, self.config.scan_match)
        except Exception as exc:  # a bad scan never stops localization
            self._error("scan_match", exc)
            return None
        if not r.accepted:
            return None
        self.localizer.add_relative_pose(k_prev, k_now, (r.delta.x_m, r.delta.y_m, r.delta.yaw_rad),
                                         self.config.scan_match_sigmas)
        self.n_scan_matches += 1
        return est_prev, r.delta

    def _perceive(self, obs: Observation) -> None:
        scan = obs.scan
        pw = self.est.transform_points(scan.points_sensor)
        # altitude of the sensor: GPS/IMU altitude on a robot; the sensor origin in simulation
        pw[:, 2] += float(scan.origin_world[2])
        self.fused.update(pw.astype(np.float32), self.est)

    def _fused_maps(self) -> MultiMap:
        """``fused.to_multimap(goal)``, rebuilt only when a scan was fused since (the layers are a
        pure function of the fused statistics; perception fuses every ``perceive_every``-th scan)."""
        key = (self.fused, self.fused.n_scans, tuple(self.goal))
        cached = self._maps_cache
        if cached is not None and cached[0][0] is key[0] and cached[0][1:] == key[1:]:
            return cached[1]
        maps = self.fused.to_multimap(tuple(self.goal))
        if self.config.geofence and self.ctx.bounds_m is not None:
            maps = with_geofence(maps, self.ctx.bounds_m)
        self._maps_cache = (key, maps)
        return maps

    def _update_belief(self, obs: Observation, maps: MultiMap) -> None:
        g = maps.grid
        if not self.belief.grid.same_as(g):  # the fused window moved: rebuild the prior there
            self.belief = ThreatBelief.from_prior(g, self.known, self.config.belief)
        dt = obs.t_s - self.last_belief_t
        if dt > 0:
            self.belief = self.belief.predicted(dt)
        self.last_belief_t = obs.t_s
        h = maps["height"]
        if g.contains(self.est.xy):
            seen = viewshed(np.where(np.isfinite(h), h, np.nan), g, self.est.xy, self._atave.target_height_m + 0.1,
                            self._atave.eye_height_m, self.config.seen_range_m)
            seen = np.asarray(seen, dtype=np.float64)
        else:
            seen = np.zeros(g.shape)
        det = np.asarray(obs.detections_xy, dtype=np.float64).reshape(-1, 2)
        det = det[g.contains(det)] if len(det) else det
        self.belief = self.belief.updated(ThreatObservation(np.clip(seen, 0, 1), det))

    def _stuck(self, t_s: float) -> bool:
        """True once per ``stuck_time_s`` without ``stuck_distance_m`` of progress: the tracked
        path is then replaced by a fresh plan whatever its cost (the controller can hold a
        feasible zero command in front of an obstacle the map does not block)."""
        t0, xy0 = self._anchor
        if not math.isfinite(t0) or float(np.hypot(*(self.est.xy - xy0))) >= self.config.stuck_distance_m:
            self._anchor = (t_s, self.est.xy.copy())
            return False
        if t_s - t0 < self.config.stuck_time_s:
            return False
        self._anchor = (t_s, self.est.xy.copy())
        self.n_stuck += 1
        return True

    def _plan(self, obs: Observation, timings: dict, stuck: bool = False) -> None:
        t0 = time.perf_counter()
        maps = self._fused_maps()
        timings["maps_ms"] = (time.perf_counter() - t0) * 1e3
        t0 = time.perf_counter()
        self._update_belief(obs, maps)
        traj = self.path if len(self.path) else None
        maps, res = threat_layers(maps, self.belief.p, traj, self._atave)
        if self.config.planner == "encomp":
            maps = with_cover_attraction(maps, self.config.cover_weight)
        if self.config.predict_unknown:
            maps = with_predicted_unknown(maps, res.phi, self.config.unknown_phi_floor)
        timings["atave_ms"] = (time.perf_counter() - t0) * 1e3
        t0 = time.perf_counter()
        if self._over_budget is not None and self._over_budget(obs.t_s):
            return self._planner_timeout(obs, maps, res)  # injected: the call is skipped, its result too late
        pr = self._planner.plan(maps, self.est, self._goal_in(maps.grid), ranker=self.critic)
        timings["planner_ms"] = (time.perf_counter() - t0) * 1e3
        if self.config.planner_budget_ms is not None and timings["planner_ms"] > self.config.planner_budget_ms:
            return self._planner_timeout(obs, maps, res)
        for k, v in pr.timings_ms.items():
            timings[f"planner.{k}"] = v
        self.maps, self.atave_result, self.last_plan = maps, res, pr
        if pr.status.has_path and len(pr.path_m) >= 2 and (stuck or not self._keep_current_path(maps, pr)):
            self.path = np.asarray(pr.path_m, dtype=np.float64)
        if pr.status.has_path and len(pr.path_m) >= 2:  # a fresh plan confirmed a path (kept or new): not stale
            self.path_t = obs.t_s
        self.last_plan_t = obs.t_s
        return True

    def _goal_in(self, grid) -> np.ndarray:
        """The goal, or when the rolling map window has left it behind (a detour far from
        the start-goal line), the point of the window nearest to it, one cell inside: the
        planner then leads towards the goal instead of failing with GOAL_OUTSIDE_MAP and
        leaving the robot stopped (measured: forest seed 1 stood for 110 s)."""
        if grid.contains(self.goal):
            return self.goal
        x0, x1, y0, y1 = grid.extent_m
        m = grid.resolution_m
        return np.array([min(max(self.goal[0], x0 + m), x1 - m), min(max(self.goal[1], y0 + m), y1 - m)])

    def _planner_timeout(self, obs: Observation, maps: MultiMap, res) -> bool:
        """Over budget: fresh maps for the supervisor, the previous path kept (stop when none)."""
        self.n_planner_timeouts += 1
        self.maps, self.atave_result = maps, res
        self.last_plan_t = obs.t_s
        return False

    def _keep_current_path(self, maps: MultiMap, pr) -> bool:
        """Hysteresis: keep tracking the current path unless the fresh plan is cheaper by more
        than ``switch_margin`` on the current maps (both priced by the planner's objective).

        Without it, near-equal candidates from a sampled roadmap alternate between replans and
        the robot dithers on the spot (measured on forest: 40 s turning in place). A current
        path that became blocked or more exposed costs more and is dropped at once."""
        m = self.config.switch_margin
        if m <= 0 or len(self.path) < 2:
            return False
        try:
            ref = ReferencePath(self.path)
        except InputError:
            return False
        if float(ref.distance(self.est.xy)) > self.config.switch_off_path_m:
            return False
        s = ref.project(self.est.xy)
        rest = np.vstack([ref.point(s)[None], ref.xy[ref.s > s + 1e-6]])
        if len(rest) < 2 or ref.length_m - s < 2.0:
            return False
        from planners.registry import path_costs

        old, new = (c.cost for c in path_costs(maps, [rest, pr.path_m], self._planner_config.cost))
        return math.isfinite(old) and old <= (1.0 + m) * new

    def _control(self) -> tuple[tuple[float, float], str, dict]:
        if self.maps is None or len(self.path) < 2:
            return (0.0, 0.0), "stop", {}
        dec, thr, _ = supervised_command(self.supervisor, self.maps, self.est, self.path, self.cmd)
        return dec.command, dec.source, {"threat_level": thr, "v_max": dec.v_max_mps}

    # ------------------------------------------------------------------ the cycle
    def act(self, obs: Observation) -> Action:
        if not isinstance(obs, Observation):
            raise InputError(f"obs must be an Observation, got {type(obs).__name__}")
        timings: dict[str, float] = {}
        mode = "track"
        plan_snap = None
        t_cycle = time.perf_counter()
        try:
            t0 = time.perf_counter()
            self._localize(obs)
            timings["localize_ms"] = (time.perf_counter() - t0) * 1e3
        except Exception as exc:  # dead-reckon on odometry alone
            self._error("localize", exc)
            self.est = obs.odom.pose
        if float(np.hypot(*(self.goal - self.est.xy))) <= self.config.goal_tolerance_m:
            self.cmd = (0.0, 0.0)
            return Action(0.0, 0.0, "stop", self.est, timings)
        # due by time since the last fused scan, not by cycle parity: cycles skipped at the goal
        # (early return) would otherwise put the count out of phase with scans every N-th cycle
        due = obs.t_s - self.last_scan_t >= self.config.perceive_every * self._dt_s - 1e-6
        if obs.scan is not None and due:
            try:
                t0 = time.perf_counter()
                self._perceive(obs)
                timings["perception_ms"] = (time.perf_counter() - t0) * 1e3
                self.last_scan_t = obs.t_s
            except Exception as exc:
                self._error("perception", exc)
        self.k += 1
        stuck = self._stuck(obs.t_s)
        if stuck or obs.t_s - self.last_plan_t >= self.config.replan_period_s - 1e-9 or len(self.path) < 2:
            try:
                if self._plan(obs, timings, stuck) is not False:
                    mode = "replan"
                    plan_snap = self._snapshot(obs.t_s)
            except Exception as exc:
                self._error("plan", exc)
                self.last_plan_t = obs.t_s  # back off one period
        try:
            t0 = time.perf_counter()
            cmd, source, _ = self._control()
            timings["control_ms"] = (time.perf_counter() - t0) * 1e3
            mode = source if mode != "replan" else mode
        except Exception as exc:
            self._error("control", exc)
            cmd, mode = (max(0.0, self.cmd[0] - 0.1), 0.0), "error"
        cmd, mode = self._watchdog(cmd, mode, obs.t_s)
        self.cmd = (float(cmd[0]), float(cmd[1]))
        timings["cycle_ms"] = (time.perf_counter() - t_cycle) * 1e3
        return Action(self.cmd[0], self.cmd[1], mode, self.est, timings, plan_snap)

    def _watchdog(self, cmd, mode: str, t_s: float):
        """Safe degradation on stale sensing or planning (see ``NavigatorConfig.scan_timeout_s``)
        and the stuck recovery (``NavigatorConfig.stuck_clear_s``)."""
        cfg = self.config
        scan_age = t_s - self.last_scan_t
        stale = scan_age > max(cfg.scan_timeout_s, 2 * cfg.perceive_every * self._dt_s) or (
            len(self.path) >= 2 and t_s - self.path_t > cfg.path_stale_s)
        if scan_age > cfg.scan_stop_s:
            self.n_watchdog_stops += 1
            cmd, mode = (0.0, 0.0), "stop"
        elif stale and cmd[0] > cfg.degraded_speed_mps:
            self.n_degraded += 1
            f = cfg.degraded_speed_mps / cmd[0]
            cmd = (cmd[0] * f, cmd[1] * f)
        if abs(cmd[0]) >= 0.05:
            self._slow_since = None
        elif self._slow_since is None:
            self._slow_since = t_s
        elif t_s - self._slow_since >= cfg.stuck_clear_s - 1e-9:
            self._clear_map()
            self._slow_since = t_s
        return cmd, mode

    def _clear_map(self) -> None:
        """Forget the fused map (same window); new scans rebuild it. The belief is kept."""
        f = self.fused
        g = f.grid
        self.fused = FusedMap(f.n * f.resolution_m, f.resolution_m, f.config, recenter_m=f.recenter_m,
                              center_xy_m=(g.x_min_m + 0.5 * f.n * g.resolution_m,
                                           g.y_min_m + 0.5 * f.n * g.resolution_m),
                              ground_prior=f.ground_prior)
        self.n_map_clears += 1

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
