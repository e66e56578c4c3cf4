"""Fault injection for closed-loop evaluation (top layer).

A fault is one more axis of the evaluation grid (``encomp eval --faults ...``);
``none`` is the baseline. Each fault is injected by wrapping what the policy sees
(:class:`FaultInjector` sits between the runner and the policy) or, for the
:class:`~encomp.navigator.Navigator`, through its two fault hooks
(:meth:`~encomp.navigator.Navigator.install_fault_hooks`). The simulator itself is
never touched: its random stream is the same with and without a fault, so a
seed's faulty run and its baseline run see the same world, noise and threats.

==================  ==========================================================
``gps-dropout``     no GPS fix for ``gps_outage_s`` (60 s) from a seeded onset
``lidar-blackout``  no LiDAR scan for ``lidar_blackout_s`` (1 s) from a seeded onset
``dropped-scans``   each scan lost with probability ``scan_drop_rate`` (20 %)
``mpc-failure``     each MPC solve reports ``failed`` with probability
                    ``mpc_fail_rate`` (10 %): the safety supervisor hands over to the DWA
``planner-timeout`` every replan within ``planner_timeout_s`` (10 s) from a seeded
                    onset runs over its time budget: its result is discarded and
                    the robot keeps tracking the previous path (stops when it has none)
==================  ==========================================================

Onset of the windowed faults (GPS, LiDAR, planner): uniform in
``[onset_frac[0], onset_frac[1]] · H`` with ``H = min(time limit, --max-time,
straight-line distance start→goal / nominal_speed_mps)``, i.e. in the first half
of the run a robot at 1 m/s would need: the fault hits while the robot is still
under way, whatever the time limit. The draws come from
``numpy.random.default_rng((seed, salt))`` with one salt per fault, independent of
the simulator's generator; per-event draws (a scan, an MPC solve) are a pure
function of ``(seed, salt, index)``, so a schedule is reproducible and frozen.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from encomp import _validate as V
from encomp.errors import ConfigError, InputError
from encomp.types import Action, MissionContext, Observation

__all__ = ["FAULT_NAMES", "without_gps", "UnknownFaultError", "FaultConfig", "FaultSchedule", "FaultInjector", "FailingMpc",
           "check_fault", "parse_faults", "inject_faults", "fault_horizon_s"]

FAULT_NAMES = ("none", "gps-dropout", "lidar-blackout", "dropped-scans", "mpc-failure", "planner-timeout")
_SALT = {name: 7919 * (k + 1) for k, name in enumerate(FAULT_NAMES)}
_WINDOWED = ("gps-dropout", "lidar-blackout", "planner-timeout")



def without_gps(obs: Observation) -> Observation:
    """``obs`` with its GPS fix withheld (not available, NaN position, same σ)."""
    from encomp.types import GpsFix

    return replace(obs, gps=GpsFix(False, np.full(2, np.nan), obs.gps.sigma_m))

class UnknownFaultError(InputError):
    """A fault name that :data:`FAULT_NAMES` does not hold."""


def check_fault(name: str) -> str:
    """``name`` if it is a known fault, else :class:`UnknownFaultError` naming it."""
    if not isinstance(name, str) or name not in FAULT_NAMES:
        raise UnknownFaultError(f"fault {name!r} does not exist (known: {', '.join(FAULT_NAMES)})")
    return name


def parse_faults(spec: str | list[str] | tuple[str, ...] | None) -> list[str]:
    """Fault names from ``"a,b"`` or a list; ``none`` (the baseline) always comes first.

    Raises:
        UnknownFaultError: a name that is not a fault.
    """
    if spec is None:
        return ["none"]
    names = [s.strip() for s in spec.split(",")] if isinstance(spec, str) else list(spec)
    names = [check_fault(n) for n in names if n]
    return ["none"] + [n for k, n in enumerate(names) if n != "none" and n not in names[:k]]


@dataclass(frozen=True)
class FaultConfig:
    """Fault magnitudes (the issue's figures) and the onset rule (module docstring)."""

    gps_outage_s: float = 60.0
    lidar_blackout_s: float = 1.0
    scan_drop_rate: float = 0.2
    mpc_fail_rate: float = 0.1
    planner_timeout_s: float = 10.0
    onset_frac: tuple[float, float] = (0.1, 0.5)
    nominal_speed_mps: float = 1.0

    def __post_init__(self) -> None:
        V.check_fields(self, gps_outage_s=V.positive, lidar_blackout_s=V.positive,
                       scan_drop_rate=(V.in_range, 0.0, 1.0), mpc_fail_rate=(V.in_range, 0.0, 1.0),
                       planner_timeout_s=V.positive, nominal_speed_mps=V.positive)
        a, b = (float(x) for x in self.onset_frac)
        if not (0.0 <= a <= b <= 1.0):
            raise ConfigError(f"FaultConfig.onset_frac must satisfy 0 <= lo <= hi <= 1, got {self.onset_frac!r}")
        object.__setattr__(self, "onset_frac", (a, b))


def _u(seed: int, salt: int, k: int) -> float:
    """A uniform draw that is a pure function of ``(seed, salt, k)``."""
    return float(np.random.default_rng((int(seed) & 0xFFFFFFFF, salt, int(k))).random())


@dataclass(frozen=True)
class FaultSchedule:
    """When and how one fault strikes in one run (frozen, reproducible from the seed).

    Attributes:
        fault: one of :data:`FAULT_NAMES`.
        seed: the run's seed.
        window_s: ``[t0, t1)`` of a windowed fault (GPS, LiDAR, planner), else ``None``.
        rate: per-event probability of ``dropped-scans`` / ``mpc-failure``, else 0.
    """

    fault: str
    seed: int
    window_s: tuple[float, float] | None = None
    rate: float = 0.0

    def __post_init__(self) -> None:
        check_fault(self.fault)

    @classmethod
    def build(cls, fault: str, seed: int, horizon_s: float, config: FaultConfig = FaultConfig()) -> "FaultSchedule":
        """The schedule of ``fault`` for a run of about ``horizon_s`` seconds (see the module docstring)."""
        check_fault(fault)
        if not (math.isfinite(horizon_s) and horizon_s > 0):
            raise InputError(f"horizon_s must be finite and > 0, got {horizon_s!r}")
        if fault in _WINDOWED:
            lo, hi = config.onset_frac
            t0 = (lo + (hi - lo) * _u(seed, _SALT[fault], 0)) * horizon_s
            t0 = round(t0, 1)  # on the 10 Hz cycle grid
            length = {"gps-dropout": config.gps_outage_s, "lidar-blackout": config.lidar_blackout_s,
                      "planner-timeout": config.planner_timeout_s}[fault]
            return cls(fault, int(seed), (t0, t0 + length))
        rate = {"dropped-scans": config.scan_drop_rate, "mpc-failure": config.mpc_fail_rate}.get(fault, 0.0)
        return cls(fault, int(seed), None, rate)

    def in_window(self, t_s: float) -> bool:
        return self.window_s is not None and self.window_s[0] - 1e-9 <= t_s < self.window_s[1] - 1e-9

    def gps_off(self, t_s: float) -> bool:
        return self.fault == "gps-dropout" and self.in_window(t_s)

    def lidar_off(self, t_s: float) -> bool:
        return self.fault == "lidar-blackout" and self.in_window(t_s)

    def scan_dropped(self, step: int) -> bool:
        """Whether the scan of cycle ``step`` is lost."""
        return self.fault == "dropped-scans" and _u(self.seed, _SALT[self.fault], step) < self.rate

    def mpc_fails(self, call: int) -> bool:
        """Whether the ``call``-th MPC solve of the run is forced to fail."""
        return self.fault == "mpc-failure" and _u(self.seed, _SALT[self.fault], call) < self.rate

    def planner_over_budget(self, t_s: float) -> bool:
        return self.fault == "planner-timeout" and self.in_window(t_s)

    def as_dict(self) -> dict:
        return {"fault": self.fault, "seed": self.seed, "window_s": list(self.window_s) if self.window_s else None,
                "rate": self.rate}


class FailingMpc:
    """An MPC controller whose solves fail on the schedule's cycles (status ``failed``).

    A forced failure skips the real solve (a failing solver returns nothing usable) and
    returns :class:`~encomp.control.MpcResult` with status ``FAILED``; the
    :class:`~encomp.control.SafetySupervisor` then hands over to the DWA. Anything else
    is the wrapped controller's.
    """

    def __init__(self, mpc, fails):
        self.mpc = mpc
        self.fails = fails
        self.n_calls = 0
        self.n_forced = 0

    def solve(self, pose, path, *, v_max_mps: float, omega_max_radps: float, current_command=(0.0, 0.0),
              obstacles_xy_m=None):
        from encomp.control import MpcResult, MpcStatus

        k = self.n_calls
        self.n_calls += 1
        if self.fails(k):
            self.n_forced += 1
            x0 = np.asarray(pose.as_array() if hasattr(pose, "as_array") else pose, dtype=np.float64).ravel()
            n = int(getattr(self.mpc.config, "horizon_steps", 1))
            return MpcResult(MpcStatus.FAILED, (0.0, 0.0), np.tile(x0, (n + 1, 1)), np.zeros((n, 2)),
                             np.tile(x0, (n + 1, 1)), math.inf, 0.0, 0, "injected", float(v_max_mps),
                             float(omega_max_radps), "fault injection: mpc-failure")
        return self.mpc.solve(pose, path, v_max_mps=v_max_mps, omega_max_radps=omega_max_radps,
                              current_command=current_command, obstacles_xy_m=obstacles_xy_m)

    def __getattr__(self, name):
        if name == "mpc":  # not set yet (copy, unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.mpc, name)


@dataclass
class _Counts:
    gps_withheld: int = 0
    scans_dropped: int = 0
    scans_seen: int = 0
    mpc_calls: int = 0
    mpc_forced_failures: int = 0
    planner_timeouts: int = 0
    hooks: bool = False


class FaultInjector:
    """A policy wrapper that injects one fault (see the module docstring).

    Sensor faults mask the :class:`~encomp.evaluation.runner.Observation` handed to the
    policy; ``mpc-failure`` and ``planner-timeout`` need a policy with
    ``install_fault_hooks`` (the :class:`~encomp.navigator.Navigator`) and are no-ops
    for others (``stats()["hooks"]`` says whether they were installed).
    """

    def __init__(self, policy, schedule: FaultSchedule):
        self.inner = policy
        self.schedule = schedule
        self.name = getattr(policy, "name", type(policy).__name__)
        self._counts = _Counts()
        self._mpc: FailingMpc | None = None

    def reset(self, context: MissionContext) -> None:
        self.inner.reset(context)
        self._dt = float(context.dt_s)
        self._counts = _Counts()
        self._mpc = None
        s = self.schedule
        install = getattr(self.inner, "install_fault_hooks", None)
        if install is not None and s.fault in ("mpc-failure", "planner-timeout"):
            def wrap(mpc):
                self._mpc = FailingMpc(mpc, s.mpc_fails)
                return self._mpc

            def over_budget(t_s: float) -> bool:
                hit = s.planner_over_budget(t_s)
                self._counts.planner_timeouts += hit
                return hit

            if s.fault == "mpc-failure":
                install(mpc_wrapper=wrap)
            else:
                install(planner_over_budget=over_budget)
            self._counts.hooks = True

    def act(self, obs: Observation) -> Action:
        s, c = self.schedule, self._counts
        if obs.gps.available and s.gps_off(obs.t_s):
            obs = without_gps(obs)
            c.gps_withheld += 1
        if obs.scan is not None:
            c.scans_seen += 1
            if s.lidar_off(obs.t_s) or s.scan_dropped(int(round(obs.t_s / self._dt))):
                obs = replace(obs, scan=None)
                c.scans_dropped += 1
        return self.inner.act(obs)

    def stats(self) -> dict:
        """What was injected in the run, plus the policy's own degradation counters."""
        c = self._counts
        if self._mpc is not None:
            c.mpc_calls, c.mpc_forced_failures = self._mpc.n_calls, self._mpc.n_forced
        out = {"fault": self.schedule.fault, "schedule": self.schedule.as_dict(), "hooks": c.hooks,
               "gps_withheld": c.gps_withheld, "scans_seen": c.scans_seen, "scans_dropped": c.scans_dropped,
               "mpc_calls": c.mpc_calls, "mpc_forced_failures": c.mpc_forced_failures,
               "planner_timeouts": c.planner_timeouts}
        sup = getattr(self.inner, "supervisor", None)
        if sup is not None and hasattr(sup, "n_takeovers"):
            out["supervisor_takeovers"] = dict(sup.n_takeovers)
        for k in ("n_degraded", "n_watchdog_stops", "n_planner_timeouts", "n_map_clears", "n_errors"):
            if hasattr(self.inner, k):
                out[k] = int(getattr(self.inner, k))
        return out


def fault_horizon_s(context_or_scenario, max_time_s: float | None = None,
                    config: FaultConfig = FaultConfig()) -> float:
    """``H`` of the onset rule: min(time limit, ``max_time_s``, distance / nominal speed)."""
    scn = context_or_scenario
    start = np.asarray(scn.start.xy, dtype=float)
    d = float(np.hypot(*(np.asarray(scn.goal_xy, dtype=float) - start)))
    h = min(float(scn.time_limit_s), max(d, 1.0) / config.nominal_speed_mps)
    if max_time_s is not None:
        h = min(h, float(max_time_s))
    return max(h, 1.0)


def inject_faults(policy, fault: str, scenario, seed: int, max_time_s: float | None = None,
                  config: FaultConfig = FaultConfig()):
    """``policy`` itself for ``none``, else a :class:`FaultInjector` with the run's schedule."""
    check_fault(fault)
    if fault == "none":
        return policy
    return FaultInjector(policy, FaultSchedule.build(fault, seed, fault_horizon_s(scenario, max_time_s, config), config))
