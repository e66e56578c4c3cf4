"""The robot's interface types (core layer): sensor readings, observations, actions,
the mission, and what a replan reports.

Everything a policy sees or returns is defined here, so robot code (stages,
planners, the critic, the pipeline and the :class:`~encomp.Navigator`) runs on a
robot's data with no simulator installed. The simulator and the evaluation
harness produce and consume these types; they never define them.

Frames and units: world frame (x east, y north, z up), metres, radians, seconds.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from encomp import _validate as V
from encomp.errors import InputError
from encomp.geometry import Pose2

__all__ = ["OdomReading", "GpsFix", "LidarScan", "Observation", "Action", "MissionContext", "PlanSnapshot",
           "Policy", "MODES"]


@dataclass(frozen=True)
class OdomReading:
    """Wheel odometry: measured ``(v, ω)`` over the last step (m/s, rad/s), the integrated
    odometry pose and the increment ``delta`` of the last step (in the previous pose's frame)."""

    v_mps: float
    omega_radps: float
    pose: Pose2
    delta: Pose2


@dataclass(frozen=True)
class GpsFix:
    """A GPS fix (world frame, m); ``available`` is False during dropouts (``xy_m`` is then NaN)."""

    available: bool
    xy_m: np.ndarray
    sigma_m: float


@dataclass(frozen=True)
class LidarScan:
    """One LiDAR revolution.

    Attributes:
        points_sensor: ``(N, 3)`` float32 returns in the sensor frame (x forward, z up; level).
        points_world: ``(N, 3)`` float32 the same returns in the world frame (as registered by
            whoever made the scan: ground truth in simulation; robot code uses ``points_sensor``).
        origin_world: ``(3,)`` sensor position in the world frame (its altitude is what robot
            code reads: GPS/IMU altitude on a robot).
        pose: the robot pose the scan was taken at (ground truth in simulation).
        ring: ``(N,)`` beam index of each return.
        t_s: time stamp, s.
    """

    points_sensor: np.ndarray
    points_world: np.ndarray
    origin_world: np.ndarray
    pose: Pose2
    ring: np.ndarray
    t_s: float = 0.0

    def __len__(self) -> int:
        return len(self.points_world)


@dataclass(frozen=True)
class MissionContext:
    """What the robot is told before it starts: the goal, the start pose, the world
    bounds, the known threats (priors: position, eye height, range) and the time limit.

    Attributes:
        goal_xy: goal (x, y), m.
        start: start pose.
        bounds_m: operating area ``(x_min, y_min, x_max, y_max)``, m.
        known_threats_xy: ``(M, 2)`` known threat positions, m.
        known_threats_range_m, known_threats_eye_m: ``(M,)`` their sensing range and eye height, m.
        time_limit_s: mission time limit, s.
        dt_s: control period, s.
        goal_tolerance_m: the mission's arrival radius, m.
        seed: the episode's seed; every random draw of the policy (planner sampling
            included) derives from it.

    Raises:
        InputError: a field of the wrong type, shape or range, naming it (``context.goal_xy`` ...).
    """

    goal_xy: tuple[float, float]
    start: Pose2
    bounds_m: tuple[float, float, float, float]
    known_threats_xy: np.ndarray  # (M, 2)
    known_threats_range_m: np.ndarray  # (M,)
    known_threats_eye_m: np.ndarray  # (M,)
    time_limit_s: float
    dt_s: float
    goal_tolerance_m: float
    seed: int

    def __post_init__(self) -> None:
        if not isinstance(self.start, Pose2):
            raise InputError(f"context.start must be a Pose2, got {V.describe(self.start)}")
        goal = V.as_float_array("context.goal_xy", self.goal_xy).ravel()
        if goal.shape != (2,) or not np.all(np.isfinite(goal)):
            raise InputError(f"context.goal_xy must be a finite (x, y), m, got {V.describe(self.goal_xy)}")
        xy = V.as_float_array("context.known_threats_xy", self.known_threats_xy)
        xy = xy.reshape(0, 2) if xy.size == 0 else xy
        if xy.ndim != 2 or xy.shape[1] != 2 or not np.all(np.isfinite(xy)):
            raise InputError(f"context.known_threats_xy must be a finite (M, 2) array, m, got shape {xy.shape}")
        object.__setattr__(self, "known_threats_xy", xy)
        for name, positive in (("known_threats_range_m", True), ("known_threats_eye_m", False)):
            a = V.as_float_array(f"context.{name}", getattr(self, name))
            bad = a.ndim > 1 or bool(np.any(a <= 0) if positive else np.any(a < 0))
            a = a.ravel()
            if bad or (len(a) and (len(a) != len(xy) or not np.all(np.isfinite(a)))):
                raise InputError(f"context.{name} must be {len(xy)} finite values {'> 0' if positive else '>= 0'}, "
                                 f"got {V.describe(getattr(self, name))}")
            object.__setattr__(self, name, a)
        if not V.finite_scalar("context.dt_s", self.dt_s) > 0:
            raise InputError(f"context.dt_s must be a time step > 0, s, got {self.dt_s!r}")
        if self.bounds_m is not None:
            b = V.as_float_array("context.bounds_m", self.bounds_m).ravel()
            if b.shape != (4,) or not np.all(np.isfinite(b)) or b[2] <= b[0] or b[3] <= b[1]:
                raise InputError(f"context.bounds_m must be finite (x_min, y_min, x_max, y_max) with x_min < x_max "
                                 f"and y_min < y_max, got {V.describe(self.bounds_m)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise InputError(f"context.seed must be an int >= 0, got {self.seed!r}")

    @classmethod
    def from_scenario(cls, scn, dt_s: float, seed: int, t_s: float = 0.0) -> "MissionContext":
        """The context a scenario gives its robot (any object with the
        :class:`encomp.sim.Scenario` fields): the known threats where they are at ``t_s``."""
        xy = np.array([th.position_at(t_s)[0] for th in scn.threats]).reshape(-1, 2)
        return cls(scn.goal_xy, scn.start, scn.bounds_m, xy, np.array([t.range_m for t in scn.threats]),
                   np.array([t.eye_height_m for t in scn.threats]), scn.time_limit_s, dt_s, scn.goal_tolerance_m, seed)


@dataclass(frozen=True)
class Observation:
    """The robot's sensors at one cycle (no ground truth): time (s), odometry, GPS, the
    scan (None on cycles without one) and its own threat detections ``(K, 2)`` (world, m)."""

    t_s: float
    odom: OdomReading
    gps: GpsFix
    scan: LidarScan | None
    detections_xy: np.ndarray


@dataclass(frozen=True)
class PlanSnapshot:
    """What a replan produced, for the log: chosen path, candidates, maps."""

    t_s: float
    chosen_xy: np.ndarray  # (P, 2)
    candidates_xy: tuple[np.ndarray, ...] = ()
    maps: dict[str, np.ndarray] = field(default_factory=dict)  # layer -> (nx, ny) on `grid`
    grid_origin_m: tuple[float, float] = (0.0, 0.0)
    grid_resolution_m: float = 1.0


#: the values of :attr:`Action.mode`
MODES = ("track", "mpc", "dwa", "stop", "error", "replan")


@dataclass(frozen=True)
class Action:
    """A command (m/s, rad/s) and what the policy wants logged about the cycle."""

    v_mps: float
    omega_radps: float
    mode: str = "track"  # one of MODES
    est_pose: Pose2 | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)
    plan: PlanSnapshot | None = None


class Policy(Protocol):
    """What drives a robot: ``reset`` once per mission, ``act`` once per control cycle."""

    name: str

    def reset(self, context: MissionContext) -> None: ...

    def act(self, obs: Observation) -> Action: ...
