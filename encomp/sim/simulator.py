"""Closed-loop simulator: unicycle robot, wheel odometry, GPS, LiDAR, threats and
ground-truth exposure (simulator layer).

Everything random draws from one ``numpy.random.Generator`` seeded at
construction: the same seed and commands give the same run, bit for bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from encomp import _validate as V
from encomp.errors import InputError
from encomp.geometry import Pose2, wrap_angle
from encomp.sim.lidar import Lidar, LidarConfig
from encomp.types import GpsFix, LidarScan, OdomReading
from encomp.sim.scenario import Scenario
from encomp.sim.world import World

__all__ = ["RobotConfig", "SensorConfig", "SimConfig", "Simulator", "SimStep", "OdomReading", "GpsFix",
           "ThreatTruth", "body_points", "route_exposure"]


@dataclass(frozen=True)
class RobotConfig:
    """Clearpath-Jackal-like differential drive robot.

    Attributes:
        v_max_mps, omega_max_radps: velocity limits (v ∈ [v_min, v_max], |ω| ≤ ω_max).
        accel_max_mps2, alpha_max_radps2: acceleration limits applied per step.
        radius_m: collision radius (Jackal footprint 0.508 × 0.430 m → 0.33 m half-diagonal).
        height_m: top of the body above the ground (the LiDAR).
    """

    v_min_mps: float = 0.0
    v_max_mps: float = 2.0
    omega_max_radps: float = 1.5
    accel_max_mps2: float = 1.0
    alpha_max_radps2: float = 3.0
    radius_m: float = 0.33
    height_m: float = 0.6

    def __post_init__(self) -> None:
        V.check_fields(self, v_min_mps=V.finite, v_max_mps=V.positive, omega_max_radps=V.positive,
                       accel_max_mps2=V.positive, alpha_max_radps2=V.positive, radius_m=V.positive, height_m=V.positive)
        if self.v_min_mps > self.v_max_mps:
            raise V.ConfigError(f"RobotConfig.v_min_mps must be <= v_max_mps, got {self.v_min_mps}")


@dataclass(frozen=True)
class SensorConfig:
    """Odometry and GPS noise.

    Odometry: each run draws a scale error (σ ``odom_scale_sigma``) on v and ω and a
    gyro bias (σ ``odom_bias_sigma_radps``); each step adds white noise. GPS: fixes at
    ``gps_rate_hz`` with isotropic σ ``gps_sigma_m``, lost with ``gps_dropout_prob``
    and in every ``[t0, t1)`` of ``gps_outages_s``.
    """

    odom_v_sigma_mps: float = 0.02
    odom_omega_sigma_radps: float = 0.01
    odom_scale_sigma: float = 0.02
    odom_bias_sigma_radps: float = 0.005
    gps_rate_hz: float = 1.0
    gps_sigma_m: float = 2.0
    gps_dropout_prob: float = 0.02
    gps_outages_s: tuple[tuple[float, float], ...] = ()
    #: the robot's own threat detector (camera/LiDAR people detector): threats in line of
    #: sight of the sensor within ``detect_range_m`` are reported with position noise
    #: ``detect_sigma_m`` and probability ``detect_prob`` per step; false alarms appear
    #: at ``false_alarm_rate`` per step uniformly within range.
    detect_range_m: float = 40.0
    detect_sigma_m: float = 1.0
    detect_prob: float = 0.9
    false_alarm_rate: float = 0.01

    def __post_init__(self) -> None:
        V.check_fields(self, detect_range_m=V.positive, detect_sigma_m=V.non_negative,
                       detect_prob=(V.in_range, 0.0, 1.0), false_alarm_rate=V.non_negative)
        V.check_fields(self, odom_v_sigma_mps=V.non_negative, odom_omega_sigma_radps=V.non_negative,
                       odom_scale_sigma=V.non_negative, odom_bias_sigma_radps=V.non_negative,
                       gps_rate_hz=V.positive, gps_sigma_m=V.non_negative, gps_dropout_prob=(V.in_range, 0.0, 1.0))


@dataclass(frozen=True)
class SimConfig:
    """Simulator settings: step ``dt_s`` (10 Hz), robot, sensors, LiDAR, and the leaky
    detection model (time in sight accumulates; out of sight it decays at
    ``detection_decay`` s per s)."""

    dt_s: float = 0.1
    robot: RobotConfig = field(default_factory=RobotConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    detection_decay: float = 0.5
    stop_on_collision: bool = True

    def __post_init__(self) -> None:
        V.check_fields(self, dt_s=V.positive, detection_decay=V.non_negative)


def body_points(pose: Pose2, ground_z_m: float, robot: RobotConfig) -> np.ndarray:
    """``(5, 3)`` world points on the robot's body used for line-of-sight truth: the
    sensor on top and the four upper corners of the chassis."""
    h = robot.height_m
    local = np.array([[0.0, 0.0, h], [0.25, 0.2, 0.6 * h], [0.25, -0.2, 0.6 * h],
                      [-0.25, 0.2, 0.6 * h], [-0.25, -0.2, 0.6 * h]])
    w = pose.transform_points(local)
    w[:, 2] += ground_z_m
    return w


@dataclass(frozen=True)
class ThreatTruth:
    """Per threat at one step: position, heading, eye point, and the truth flags."""

    xy_m: np.ndarray  # (M, 2)
    heading_rad: np.ndarray  # (M,)
    eye_world: np.ndarray  # (M, 3)
    in_sight: np.ndarray  # (M,) bool: line of sight to some body point, in range and FOV
    exposure_s: np.ndarray  # (M,) leaky accumulated time in sight
    detected: np.ndarray  # (M,) bool


@dataclass(frozen=True)
class SimStep:
    """What one step produced. ``pose``/``threats`` are ground truth; odometry and GPS
    are what the robot's sensors report."""

    t_s: float
    pose: Pose2
    v_mps: float
    omega_radps: float
    odom: OdomReading
    gps: GpsFix
    threats: ThreatTruth
    detections_xy: np.ndarray  # (K, 2) the robot's own threat detections (noisy, may hold false alarms)
    exposed: bool
    collided: bool
    detected: bool
    goal_reached: bool
    timed_out: bool

    @property
    def done(self) -> bool:
        return self.collided or self.detected or self.goal_reached or self.timed_out


class Simulator:
    """A scenario in closed loop at ``1/dt_s`` Hz.

    Example::

        sim = Simulator(load_scenario("urban"), seed=0)
        step = sim.step(1.0, 0.0)          # v (m/s), ω (rad/s)
        scan = sim.scan()                   # LiDAR at the current true pose
    """

    def __init__(self, scenario: Scenario, seed: int | None = None, config: SimConfig | None = None,
                 world: World | None = None):
        self.scenario = scenario
        self.config = config or SimConfig()
        self.world = world or World(scenario)
        self.lidar = Lidar(self.config.lidar)
        self.seed = scenario.seed if seed is None else int(seed)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> SimStep:
        self.rng = np.random.default_rng(self.seed)
        s = self.config.sensors
        self.t_s = 0.0
        self.pose = self.scenario.start
        self.v = 0.0
        self.omega = 0.0
        self.odom_pose = self.scenario.start
        self._odom_scale = 1.0 + self.rng.normal(0.0, s.odom_scale_sigma, 2)
        self._odom_bias = float(self.rng.normal(0.0, s.odom_bias_sigma_radps))
        self._next_gps_t = 0.0
        self.exposure_s = np.zeros(len(self.scenario.threats))
        self.detected_by = np.zeros(len(self.scenario.threats), dtype=bool)
        self.collided = False
        self.n_steps = 0
        self.last = self._observe(OdomReading(0.0, 0.0, self.odom_pose, Pose2(0.0, 0.0, 0.0)), collided=False, dt=0.0)
        return self.last

    def ground_z(self, pose: Pose2 | None = None) -> float:
        p = pose or self.pose
        return float(self.world.terrain_height(np.array([p.x_m, p.y_m])))

    # ------------------------------------------------------------------ truth
    def threat_states(self, t_s: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(xy (M,2), heading (M,), eye (M,3))`` of every threat at time ``t_s``."""
        t = self.t_s if t_s is None else t_s
        xy, hd = [], []
        for th in self.scenario.threats:
            p, h = th.position_at(t)
            xy.append(p)
            hd.append(h)
        xy = np.asarray(xy)
        eye_z = self.world.terrain_height(xy) + np.array([th.eye_height_m for th in self.scenario.threats])
        return xy, np.asarray(hd), np.column_stack([xy, eye_z])

    def sight_truth(self, pose: Pose2, t_s: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Ground-truth sight of the robot at ``pose``: per threat, is some body point in
        true 3-D line of sight, within range and inside the field of view.
        Returns ``(in_sight (M,), xy, heading, eye)``."""
        xy, hd, eye = self.threat_states(t_s)
        body = body_points(pose, self.ground_z(pose), self.config.robot)
        return self._sight_of(body[None], xy, hd, eye)[0], xy, hd, eye

    def sight_truth_many(self, poses: np.ndarray, t_s=None, threats=None) -> np.ndarray:
        """:meth:`sight_truth` for many robot poses in one ray cast (the same truth, pose by pose).

        Args:
            poses: ``(N, 3)`` world ``x_m, y_m, yaw_rad``.
            t_s: one time (s; default: now), or a 1-D sequence of ``T`` times.
            threats: indices of the threats to test (default: all ``M``), e.g. only the
                moving ones at many times.
        Returns:
            ``(N, M)`` bool per pose and threat for one time; ``(T, N, M)`` for a sequence
            (``M``: the threats tested, in the order given).
        """
        p = np.asarray(poses, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or not np.isfinite(p).all():
            raise InputError(f"poses must be a finite (N, 3) array of x_m, y_m, yaw_rad, got shape {p.shape}")
        n_thr = len(self.scenario.threats)
        ids = np.arange(n_thr) if threats is None else np.asarray(threats, dtype=np.int64).reshape(-1)
        if ids.size and (ids.min() < 0 or ids.max() >= n_thr):
            raise InputError(f"threats must be indices in [0, {n_thr}), got {list(ids)}")
        body = self._body_many(p)

        def at(t):
            xy, hd, eye = self.threat_states(t)
            return self._sight_of(body, xy[ids], hd[ids], eye[ids], ids)

        if t_s is None or np.ndim(t_s) == 0:
            return at(t_s)
        times = np.asarray(t_s, dtype=np.float64)
        if times.ndim != 1 or not np.isfinite(times).all():
            raise InputError(f"t_s must be a finite time or a 1-D sequence of times, got shape {times.shape}")
        out = np.zeros((len(times), len(p), len(ids)), dtype=bool)
        for k, t in enumerate(times):
            out[k] = at(float(t))
        return out

    def _body_many(self, poses: np.ndarray) -> np.ndarray:
        """``(N, 5, 3)`` :func:`body_points` of poses ``(N, 3)`` on the true terrain."""
        pp = [Pose2(*q) for q in poses]
        return np.stack([body_points(q, self.ground_z(q), self.config.robot) for q in pp]).reshape(len(pp), -1, 3)

    def _sight_of(self, body: np.ndarray, xy: np.ndarray, hd: np.ndarray, eye: np.ndarray,
                  ids: np.ndarray | None = None) -> np.ndarray:
        """``(N, M)`` truth for robot bodies ``(N, 5, 3)`` against threats ``ids`` (default: all) at
        ``xy``, ``hd``, ``eye``: a body point in range and field of view, then in line of sight
        (rays only for those)."""
        n = len(body)
        if n == 0 or len(xy) == 0:
            return np.zeros((n, len(xy)), dtype=bool)
        thr = self.scenario.threats if ids is None else [self.scenario.threats[k] for k in ids]
        d = body[:, None, :, :] - eye[None, :, None, :]
        dist = np.linalg.norm(d, axis=-1)
        rng_ok = dist <= np.array([th.range_m for th in thr])[None, :, None]
        bearing = np.arctan2(d[..., 1], d[..., 0])
        half_fov = np.radians([th.fov_deg for th in thr])[None, :, None] / 2
        fov_ok = (np.abs(wrap_angle(bearing - hd[None, :, None])) <= half_fov) | (half_fov >= math.pi)
        cand = rng_ok & fov_ok  # (N, M, 5)
        los = np.zeros_like(cand)
        if cand.any():
            i, m, b = np.nonzero(cand)
            los[i, m, b] = self.world.line_of_sight_pairs(eye[m], body[i, b])
        return np.any(los, axis=2)

    def sight_map(self, grid, target_height_m: float | None = None, t_s: float | None = None) -> np.ndarray:
        """Ground-truth sight regions: ``(M,) + grid.shape`` bool, per threat, cells whose
        centre at ``target_height_m`` (default: the robot's height) above the terrain is
        in true line of sight, within range and inside the field of view."""
        h = self.config.robot.height_m if target_height_m is None else target_height_m
        xy, hd, eye = self.threat_states(t_s)
        ranges = np.array([th.range_m for th in self.scenario.threats])
        vis = self.world.visibility_truth(grid, eye, h, ranges)
        X, Y = grid.cell_centers()
        bearing = np.arctan2(Y[None] - xy[:, 1, None, None], X[None] - xy[:, 0, None, None])
        half = np.radians([th.fov_deg for th in self.scenario.threats])[:, None, None] / 2
        fov_ok = (np.abs(wrap_angle(bearing - hd[:, None, None])) <= half) | (half >= math.pi)
        return vis & fov_ok

    # ------------------------------------------------------------------ stepping
    def _observe(self, odom: OdomReading, collided: bool, dt: float) -> SimStep:
        in_sight, xy, hd, eye = self.sight_truth(self.pose)
        decay = self.config.detection_decay
        self.exposure_s = np.where(in_sight, self.exposure_s + dt, np.maximum(self.exposure_s - decay * dt, 0.0))
        det_t = np.array([th.detection_time_s for th in self.scenario.threats])
        self.detected_by |= self.exposure_s >= det_t - 1e-9  # 10 × 0.1 s sums to 0.999…
        gps = self._gps()
        dets = self._detections(eye)
        goal = np.asarray(self.scenario.goal_xy)
        reached = bool(np.hypot(self.pose.x_m - goal[0], self.pose.y_m - goal[1]) <= self.scenario.goal_tolerance_m)
        return SimStep(
            t_s=self.t_s, pose=self.pose, v_mps=self.v, omega_radps=self.omega, odom=odom, gps=gps,
            threats=ThreatTruth(xy, hd, eye, in_sight, self.exposure_s.copy(), self.detected_by.copy()),
            detections_xy=dets,
            exposed=bool(in_sight.any()), collided=collided, detected=bool(self.detected_by.any()),
            goal_reached=reached, timed_out=self.t_s >= self.scenario.time_limit_s,
        )

    def _detections(self, eye: np.ndarray) -> np.ndarray:
        s = self.config.sensors
        sensor = np.array([self.pose.x_m, self.pose.y_m, self.ground_z() + self.config.robot.height_m])
        dist = np.linalg.norm(eye - sensor[None], axis=1)
        los = self.world.line_of_sight(sensor[None], eye)[0]
        seen = los & (dist <= s.detect_range_m) & (self.rng.random(len(eye)) < s.detect_prob)
        out = eye[seen, :2] + self.rng.normal(0.0, s.detect_sigma_m, (int(seen.sum()), 2))
        if self.rng.random() < s.false_alarm_rate:
            a, r = self.rng.uniform(-math.pi, math.pi), s.detect_range_m * math.sqrt(self.rng.random())
            out = np.vstack([out, [[self.pose.x_m + r * math.cos(a), self.pose.y_m + r * math.sin(a)]]])
        return out.reshape(-1, 2)

    def _gps(self) -> GpsFix:
        s = self.config.sensors
        if self.t_s + 1e-9 < self._next_gps_t:
            return GpsFix(False, np.full(2, np.nan), s.gps_sigma_m)
        self._next_gps_t += 1.0 / s.gps_rate_hz
        noise = self.rng.normal(0.0, s.gps_sigma_m, 2)
        lost = self.rng.random() < s.gps_dropout_prob
        if lost or any(a <= self.t_s < b for a, b in s.gps_outages_s):
            return GpsFix(False, np.full(2, np.nan), s.gps_sigma_m)
        return GpsFix(True, np.array([self.pose.x_m, self.pose.y_m]) + noise, s.gps_sigma_m)

    def step(self, v_cmd_mps: float, omega_cmd_radps: float) -> SimStep:
        """Apply a command for one step ``dt_s``; returns what happened.

        The command is clipped to the robot's velocity limits and reached under its
        acceleration limits. A step that would end in collision leaves the robot
        where it was, stopped, and reports ``collided``.
        """
        if not (math.isfinite(v_cmd_mps) and math.isfinite(omega_cmd_radps)):
            raise InputError(f"command must be finite, got v={v_cmd_mps!r}, omega={omega_cmd_radps!r}")
        cfg, r = self.config, self.config.robot
        dt = cfg.dt_s
        v_t = min(max(v_cmd_mps, r.v_min_mps), r.v_max_mps)
        w_t = min(max(omega_cmd_radps, -r.omega_max_radps), r.omega_max_radps)
        self.v += float(np.clip(v_t - self.v, -r.accel_max_mps2 * dt, r.accel_max_mps2 * dt))
        self.omega += float(np.clip(w_t - self.omega, -r.alpha_max_radps2 * dt, r.alpha_max_radps2 * dt))
        new = _integrate(self.pose, self.v, self.omega, dt)
        collided = self.world.collides(np.array([new.x_m, new.y_m]), r.radius_m)
        if collided:
            self.collided = True
            self.v = self.omega = 0.0
            if not cfg.stop_on_collision:
                self.pose = new
        else:
            self.pose = new
        s = cfg.sensors
        v_m = self.v * self._odom_scale[0] + float(self.rng.normal(0.0, s.odom_v_sigma_mps)) if not collided else 0.0
        w_m = (self.omega * self._odom_scale[1] + self._odom_bias + float(self.rng.normal(0.0, s.odom_omega_sigma_radps))) if not collided else self._odom_bias
        new_odom = _integrate(self.odom_pose, v_m, w_m, dt)
        delta = self.odom_pose.between(new_odom)
        self.odom_pose = new_odom
        self.t_s = round(self.t_s + dt, 9)
        self.n_steps += 1
        self.last = self._observe(OdomReading(v_m, w_m, new_odom, delta), collided, dt)
        return self.last

    def scan(self) -> LidarScan:
        """A LiDAR revolution at the current true pose."""
        return self.lidar.scan(self.world, self.pose, self.rng, t_s=self.t_s)


def _integrate(p: Pose2, v: float, w: float, dt: float) -> Pose2:
    """Exact unicycle motion over ``dt`` (arc for ω ≠ 0)."""
    if abs(w) < 1e-9:
        return Pose2(p.x_m + v * dt * math.cos(p.yaw_rad), p.y_m + v * dt * math.sin(p.yaw_rad), p.yaw_rad)
    th1 = p.yaw_rad + w * dt
    x = p.x_m + v / w * (math.sin(th1) - math.sin(p.yaw_rad))
    y = p.y_m - v / w * (math.cos(th1) - math.cos(p.yaw_rad))
    return Pose2(x, y, wrap_angle(th1))


def route_exposure(sim: "Simulator", xy_m: np.ndarray, spacing_m: float = 0.5, t_s: float = 0.0,
                   speed_mps: float | None = None) -> np.ndarray:
    """Ground-truth exposure along a polyline: per sample point (every ``spacing_m``),
    whether some threat sees the robot there (true 3-D line of sight, range, FOV).

    Threat positions are taken at ``t_s`` (static), or, with ``speed_mps``, at the
    time a robot moving at that speed from ``t_s`` would reach each point (patrols).
    Returns a bool array; ``.mean()`` is the exposed share of the route.
    """
    xy = np.asarray(xy_m, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 1:
        raise InputError(f"xy_m must have shape (N >= 1, 2), got {xy.shape}")
    seg = np.hypot(*np.diff(xy, axis=0).T) if len(xy) > 1 else np.zeros(0)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(math.ceil(s[-1] / spacing_m)) + 1, 1)
    q = np.linspace(0.0, s[-1], n)
    px = np.interp(q, s, xy[:, 0])
    py = np.interp(q, s, xy[:, 1])
    heading = np.arctan2(np.gradient(py), np.gradient(px)) if n > 1 else np.zeros(1)
    out = np.zeros(n, dtype=bool)
    for k in range(n):
        t = t_s + (q[k] / speed_mps if speed_mps else 0.0)
        out[k] = bool(sim.sight_truth(Pose2(px[k], py[k], heading[k]), t)[0].any())
    return out
