"""Safety supervisor: MPC first, DWA when the MPC cannot be trusted; never raises.

Each cycle :meth:`SafetySupervisor.step` computes the limits
``f_v(threat, density)``, ``f_ω(threat, density)``, runs the MPC, and hands
over to the DWA when

* the MPC raised (``reason="mpc_error"``),
* its status is ``infeasible`` or ``failed`` (``"mpc_infeasible"``, ``"mpc_failed"``),
* its predicted trajectory comes within ``robot_radius_m`` of an obstacle
  point within ``COLLISION_CHECK_S`` (``"mpc_collision"``).

The DWA steers towards the point ``LOOKAHEAD_M`` ahead on the path.

Malformed inputs (NaN pose, a path with one waypoint, ...) give a braking
command with ``source="stop"`` and the error message in ``reason``; the loop
keeps running.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from encomp import _validate as V
from encomp.errors import ConfigError, EncompError
from encomp.control.dwa import DwaConfig, DwaResult, DwaStatus, dwa_command
from encomp.control.limits import VelocityLimitConfig, f_omega, f_v
from encomp.control.mpc import MpcConfig, MpcController, MpcResult, MpcStatus
from encomp.control.path import ReferencePath

__all__ = ["SupervisorConfig", "ControlDecision", "SafetySupervisor", "prediction_collides"]


#: how far into the MPC's prediction the collision check looks, s: the whole default horizon
#: (20 × 0.1 s)
COLLISION_CHECK_S = 2.0
#: the DWA's local goal lies this far ahead along the path, m: what its 1.5 s arcs reach at the
#: robot's top speed (2 m/s), so the goal is never inside the arcs
LOOKAHEAD_M = 3.0


@dataclass(frozen=True)
class SupervisorConfig:
    """Supervisor settings.

    Attributes:
        robot_radius_m: collision radius used to check the MPC prediction, m.
        brake_mps2: deceleration of the stop command on bad input, m/s².
        mpc, dwa, limits: the MPC, the DWA and the robot box of ``f_v``/``f_ω``.

    Raises:
        ConfigError: a field out of range or of the wrong type.
    """

    robot_radius_m: float = 0.4
    brake_mps2: float = 1.0
    mpc: MpcConfig = field(default_factory=MpcConfig)
    dwa: DwaConfig = field(default_factory=DwaConfig)
    limits: VelocityLimitConfig = field(default_factory=VelocityLimitConfig)

    def __post_init__(self) -> None:
        V.check_fields(self, robot_radius_m=V.non_negative, brake_mps2=V.positive)
        for name, typ in (("mpc", MpcConfig), ("dwa", DwaConfig), ("limits", VelocityLimitConfig)):
            if not isinstance(getattr(self, name), typ):
                raise ConfigError(f"SupervisorConfig.{name} must be a {typ.__name__}, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class ControlDecision:
    """One supervised control cycle.

    Attributes:
        command: ``(v_mps, omega_radps)`` to apply.
        source: ``"mpc"``, ``"dwa"`` or ``"stop"``.
        reason: why the DWA or stop took over (``""`` when the MPC drove).
        v_max_mps, omega_max_radps: limits of this cycle (``f_v``, ``f_ω``).
        mpc: the MPC result, or ``None`` when the MPC did not produce one.
        dwa: the DWA result, or ``None`` when the DWA was not needed.
    """

    command: tuple[float, float]
    source: str
    reason: str
    v_max_mps: float
    omega_max_radps: float
    mpc: MpcResult | None = None
    dwa: DwaResult | None = None


def prediction_collides(predicted: np.ndarray, obstacles_xy_m: np.ndarray | None, radius_m: float) -> bool:
    """Whether any predicted position ``(S, 2|3)`` lies within ``radius_m`` of an obstacle point ``(K, 2)``."""
    if obstacles_xy_m is None or len(obstacles_xy_m) == 0 or len(predicted) == 0:
        return False
    p = np.asarray(predicted, dtype=np.float64)[:, :2]
    o = np.asarray(obstacles_xy_m, dtype=np.float64)
    d = np.hypot(p[:, None, 0] - o[None, :, 0], p[:, None, 1] - o[None, :, 1])
    return bool(np.nanmin(d) < radius_m)


def _unit_or_worst(value) -> float:
    """``value`` as a float in [0, 1]; anything else (NaN, out of range, not a number) is 1.0."""
    try:
        if isinstance(value, (str, bytes)) or np.ndim(value) != 0:
            return 1.0
        v = float(value)
    except (TypeError, ValueError):
        return 1.0
    return v if 0.0 <= v <= 1.0 else 1.0


class SafetySupervisor:
    """MPC + DWA with threat-dependent limits; see the module docstring."""

    def __init__(self, config: SupervisorConfig = SupervisorConfig(), mpc: MpcController | None = None):
        if not isinstance(config, SupervisorConfig):
            raise ConfigError(f"config must be a SupervisorConfig, got {type(config).__name__}")
        self.config = config
        self.mpc = mpc if mpc is not None else MpcController(config.mpc)
        self.n_takeovers: dict[str, int] = {}

    def _stop(self, current_command, reason: str, vmax: float, wmax: float) -> ControlDecision:
        try:
            v0 = float(np.asarray(current_command, dtype=float).ravel()[0])
            v0 = v0 if math.isfinite(v0) else 0.0
        except Exception:
            v0 = 0.0
        v = max(0.0, min(vmax, v0 - self.config.brake_mps2 * self.config.mpc.dt_s))
        self.n_takeovers["stop"] = self.n_takeovers.get("stop", 0) + 1
        return ControlDecision((v, 0.0), "stop", reason, vmax, wmax)

    def step(self, pose, path, *, threat: float = 0.0, density: float = 0.0,
             current_command=(0.0, 0.0), obstacles_xy_m: np.ndarray | None = None) -> ControlDecision:
        """One cycle; never raises (see module docstring).

        Args:
            pose: ``Pose2`` or ``(x, y, yaw)`` world frame.
            path: a :class:`ReferencePath` or ``(N, 2)`` waypoints.
            threat, density: in [0, 1] (see :func:`~encomp.control.limits.threat_level`,
                :func:`~encomp.control.limits.obstacle_density`); NaN, out-of-range or
                non-scalar values are treated as the worst case (1.0).
            current_command: the (v, ω) being applied.
            obstacles_xy_m: ``(K, 2)`` obstacle points, world frame.
        """
        cfg = self.config
        t, d = _unit_or_worst(threat), _unit_or_worst(density)
        vmax, wmax = float(f_v(t, d, cfg.limits)), float(f_omega(t, d, cfg.limits))
        try:
            ref = path if isinstance(path, ReferencePath) else ReferencePath(path)
            x0 = np.asarray(pose.as_array() if hasattr(pose, "as_array") else pose, dtype=np.float64).ravel()
            if x0.shape != (3,) or not np.all(np.isfinite(x0)):
                raise EncompError(f"pose must be 3 finite numbers, got {pose!r}")
            obs = None if obstacles_xy_m is None else np.asarray(obstacles_xy_m, dtype=np.float64).reshape(-1, 2)
            u0 = np.asarray(current_command, dtype=np.float64).ravel()
            if u0.shape != (2,) or not np.all(np.isfinite(u0)):
                raise EncompError(f"current_command must be 2 finite numbers, got {current_command!r}")
        except (EncompError, ValueError, TypeError) as exc:
            return self._stop(current_command, f"invalid_input: {exc}", vmax, wmax)

        mpc_res: MpcResult | None = None
        reason = ""
        try:
            mpc_res = self.mpc.solve(x0, ref, v_max_mps=vmax, omega_max_radps=wmax, current_command=tuple(u0),
                                     obstacles_xy_m=obs)
        except Exception as exc:  # the loop must not die on a solver bug
            reason = f"mpc_error: {type(exc).__name__}: {exc}"
        if mpc_res is not None:
            if mpc_res.status == MpcStatus.INFEASIBLE:
                reason = "mpc_infeasible"
            elif mpc_res.status == MpcStatus.FAILED:
                reason = "mpc_failed"
            else:
                n_check = int(round(COLLISION_CHECK_S / cfg.mpc.dt_s)) + 1
                if prediction_collides(mpc_res.predicted[:n_check], obs, cfg.robot_radius_m):
                    reason = "mpc_collision"
        if not reason:
            return ControlDecision(mpc_res.command, "mpc", "", vmax, wmax, mpc_res)
        key = reason.split(":")[0]
        self.n_takeovers[key] = self.n_takeovers.get(key, 0) + 1
        try:
            s = ref.project(x0[:2])
            goal = ref.point(min(ref.length_m, s + LOOKAHEAD_M))
            dres = dwa_command(x0, u0, goal, obs, v_max_mps=vmax, omega_max_radps=wmax, config=cfg.dwa)
        except Exception as exc:
            return self._stop(u0, f"{reason}; dwa_error: {exc}", vmax, wmax)
        if dres.status == DwaStatus.NO_ADMISSIBLE:
            reason = f"{reason}; dwa: no admissible command, braking"
        return ControlDecision(dres.command, "dwa", reason, vmax, wmax, mpc_res, dres)
