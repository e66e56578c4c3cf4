"""Dynamic Window Approach safety layer (Fox, Burgard, Thrun 1997; paper: Implementation Details).

The dynamic window is the set of (v, ω) reachable within one control period
from the current command under the acceleration limits, intersected with the
cycle's limits (``f_v``, ``f_ω``); ``N_V × N_OMEGA`` samples of it (plus ω = 0)
are rolled out as constant (v, ω) arcs over ``SIM_TIME_S`` in steps of
``SIM_DT_S``. A sample is admissible when the arc keeps
``robot_radius_m`` clear of every obstacle point and the robot can still stop
before the nearest obstacle on the arc (``v <= sqrt(2 · a_brake · dist)``);
arcs clear over the whole ``SIM_TIME_S`` are preferred: stoppable-but-colliding
arcs are admissible only when no clear arc exists, and then slower is scored higher.
The score of an admissible sample is::

    W_HEADING · heading + W_CLEARANCE · clearance + W_SPEED · v / v_max

with ``heading = 1 − |angle(goal − arc end) − θ_end| / π``, and ``clearance``
the arc's minimum clearance, capped at ``CLEARANCE_CAP_M`` and normalised to [0, 1].
With no admissible sample the command is the hardest allowed braking with ω = 0.
The upper-case names are this module's tuned constants.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from encomp import _validate as V
from encomp.errors import InputError
from encomp.control.path import unicycle_rollout

__all__ = ["DwaConfig", "DwaStatus", "DwaResult", "dwa_command"]


class DwaStatus(str, enum.Enum):
    OK = "ok"
    NO_ADMISSIBLE = "no_admissible"  #: every sample collides; braking command returned


#: each sample is rolled out this long, s: the time to stop from 1.5 m/s at 1 m/s²
SIM_TIME_S = 1.5
#: rollout step, s (the control period)
SIM_DT_S = 0.1
#: samples across the window: speeds × yaw rates (ω = 0 is added, so straight on is a sample)
N_V = 9
N_OMEGA = 21
#: clearance beyond this no longer raises the score, m: in the open every arc is as good
CLEARANCE_CAP_M = 2.0
#: score weights: heading first (the DWA runs to bring the robot back to its path safely), then
#: clearance, then speed
W_HEADING = 1.0
W_CLEARANCE = 0.6
W_SPEED = 0.4


@dataclass(frozen=True)
class DwaConfig:
    """DWA settings (see module docstring).

    Attributes:
        control_dt_s: control period, s: the window is what the robot reaches in one.
        accel_max_mps2, alpha_max_radps2: the robot's acceleration limits.
        robot_radius_m: collision radius, m.

    Raises:
        ConfigError: a field out of range (names the field and the value).
    """

    control_dt_s: float = 0.1
    accel_max_mps2: float = 1.0
    alpha_max_radps2: float = 3.0
    robot_radius_m: float = 0.4

    def __post_init__(self) -> None:
        V.check_fields(self, control_dt_s=V.positive, accel_max_mps2=V.positive,
                       alpha_max_radps2=V.positive, robot_radius_m=V.non_negative)


@dataclass(frozen=True)
class DwaResult:
    """Outcome of one DWA cycle.

    Attributes:
        status: :class:`DwaStatus`.
        command: ``(v_mps, omega_radps)``.
        trajectory: ``(S, 3)`` the chosen arc (poses after each ``SIM_DT_S``).
        score: score of the chosen sample (``-inf`` when none was admissible).
        min_clearance_m: clearance of the chosen arc.
        n_admissible: number of admissible samples out of ``n_samples``.
    """

    status: DwaStatus
    command: tuple[float, float]
    trajectory: np.ndarray
    score: float
    min_clearance_m: float
    n_admissible: int
    n_samples: int


def _clearance(traj_xy: np.ndarray, obstacles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per arc: min distance to obstacles ``(K,)`` and path length up to the closest approach."""
    K, S, _ = traj_xy.shape
    if len(obstacles) == 0:
        return np.full(K, np.inf), np.full(K, np.inf)
    d = np.hypot(traj_xy[..., None, 0] - obstacles[None, None, :, 0],
                 traj_xy[..., None, 1] - obstacles[None, None, :, 1]).min(axis=-1)  # (K, S)
    return d.min(axis=1), d


def dwa_command(pose, current_command, goal_xy_m, obstacles_xy_m, *, v_max_mps: float, omega_max_radps: float,
                config: DwaConfig = DwaConfig()) -> DwaResult:
    """Best admissible (v, ω) in the dynamic window.

    Args:
        pose: ``(x, y, yaw)`` or ``Pose2``, world frame.
        current_command: current (v, ω).
        goal_xy_m: ``(2,)`` local goal (e.g. a look-ahead point on the path), world frame.
        obstacles_xy_m: ``(K, 2)`` obstacle points, world frame (may be empty).
        v_max_mps, omega_max_radps: the cycle's limits.
    """
    c = config
    x0 = V.as_float_array("pose", pose.as_array() if hasattr(pose, "as_array") else pose).ravel()
    if x0.shape != (3,) or not np.all(np.isfinite(x0)):
        raise InputError(f"pose must be 3 finite numbers (x, y, yaw), got {pose!r}")
    u0 = V.as_float_array("current_command", current_command).ravel()
    if u0.shape != (2,) or not np.all(np.isfinite(u0)):
        raise InputError(f"current_command must be 2 finite numbers, got {current_command!r}")
    g = V.as_float_array("goal_xy_m", goal_xy_m).ravel()
    if g.shape != (2,) or not np.all(np.isfinite(g)):
        raise InputError(f"goal_xy_m must be 2 finite numbers, got {goal_xy_m!r}")
    obs = V.as_float_array("obstacles_xy_m", obstacles_xy_m if obstacles_xy_m is not None else np.zeros((0, 2)))
    if obs.ndim != 2 or obs.shape[1] != 2:
        raise InputError(f"obstacles_xy_m must have shape (K, 2), got {obs.shape}")
    obs = obs[np.all(np.isfinite(obs), axis=1)]
    for name, val in (("v_max_mps", v_max_mps), ("omega_max_radps", omega_max_radps)):
        V.finite_scalar(name, val, lo=0.0)
    v_lo = max(0.0, u0[0] - c.accel_max_mps2 * c.control_dt_s)
    v_hi = min(float(v_max_mps), u0[0] + c.accel_max_mps2 * c.control_dt_s)
    if v_hi < v_lo:  # limit dropped below the current speed: the limit wins
        v_lo = v_hi = float(v_max_mps)
    w_lo = max(-float(omega_max_radps), u0[1] - c.alpha_max_radps2 * c.control_dt_s)
    w_hi = min(float(omega_max_radps), u0[1] + c.alpha_max_radps2 * c.control_dt_s)
    if w_hi < w_lo:
        w_lo = w_hi = float(np.clip(u0[1], -omega_max_radps, omega_max_radps))
    vs = np.linspace(v_lo, v_hi, N_V)
    ws = np.unique(np.concatenate([np.linspace(w_lo, w_hi, N_OMEGA), [np.clip(0.0, w_lo, w_hi)]]))
    V_, W_ = np.meshgrid(vs, ws, indexing="ij")
    V_, W_ = V_.ravel(), W_.ravel()
    n_steps = max(1, int(round(SIM_TIME_S / SIM_DT_S)))
    traj = unicycle_rollout(x0, V_, W_, SIM_DT_S, n_steps)  # (K, S, 3)
    clear_min, d_all = _clearance(traj[..., :2], obs)
    if len(obs):
        # Fox et al.: an arc that meets an obstacle is admissible only if the
        # robot can brake to a stop before the first colliding step.
        near = d_all <= c.robot_radius_m
        first = np.where(near.any(axis=1), near.argmax(axis=1), n_steps)
        dist_to_hit = V_ * SIM_DT_S * first
        free = clear_min > c.robot_radius_m
        stoppable = (first >= 1) & (V_ * V_ / (2.0 * c.accel_max_mps2) < dist_to_hit - 1e-9)
        # as a safety layer, prefer arcs that stay clear over the whole horizon;
        # arcs that only stay stoppable are used when no free arc exists
        any_free = bool(np.any(free))
        admissible = free if any_free else stoppable
    else:
        any_free = True
        admissible = np.ones_like(V_, dtype=bool)
    end = traj[:, -1, :]
    ang = np.arctan2(g[1] - end[:, 1], g[0] - end[:, 0])
    head = 1.0 - np.abs((ang - end[:, 2] + np.pi) % (2 * np.pi) - np.pi) / np.pi
    clear = np.minimum(np.where(np.isfinite(clear_min), clear_min, CLEARANCE_CAP_M), CLEARANCE_CAP_M)
    clear = clear / CLEARANCE_CAP_M
    vnorm = V_ / max(float(v_max_mps), 1e-9)
    if not any_free:  # every arc meets an obstacle: prefer slowing down
        vnorm = 1.0 - vnorm
    score = W_HEADING * head + W_CLEARANCE * clear + W_SPEED * vnorm
    n_adm = int(np.count_nonzero(admissible))
    if n_adm == 0:
        v_brake = max(0.0, min(float(v_max_mps), u0[0] - c.accel_max_mps2 * c.control_dt_s))
        tr = unicycle_rollout(x0, np.array([v_brake]), np.array([0.0]), SIM_DT_S, n_steps)[0]
        cm, _ = _clearance(tr[None, :, :2], obs)
        return DwaResult(DwaStatus.NO_ADMISSIBLE, (v_brake, 0.0), tr, -math.inf, float(cm[0]), 0, len(V_))
    score = np.where(admissible, score, -np.inf)
    k = int(np.argmax(score))
    return DwaResult(DwaStatus.OK, (float(V_[k]), float(W_[k])), traj[k], float(score[k]), float(clear_min[k]),
                     n_adm, len(V_))
