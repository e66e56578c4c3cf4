"""CasADi MPC tracking a waypoint path with threat-dependent velocity limits.

Model: unicycle ``ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω``, one RK4 step per
interval of ``dt_s`` (multiple shooting), ``N = horizon_steps`` intervals
(default 20 × 0.1 s = 2 s). Decision variables are ordered stage-wise
``[x_0, u_0, x_1, u_1, …, x_N]`` so that structure-exploiting solvers see the
OCP structure.

Cost (sum over k): ``Q_POS ‖p_k − r_k‖² + Q_YAW (θ_k − θr_k)² + R_V (v_k − v_ref,k)²
+ R_OMEGA ω_k² + R_DV Δv_k² + R_DOMEGA Δω_k²`` plus ``Q_TERMINAL`` times the
terminal position error, plus the clearance penalty
``W_CLEAR Σ_k Σ_m max(0, SAFE_DISTANCE_M − ‖p_k − o_m‖)²`` over ``MAX_OBSTACLES``
obstacle points ``o_m`` (solver parameters; unused slots are parked far away).
The upper-case names are this module's tuned constants.

Limits: the robot's physical box (``v ∈ [0, 2]``, ``|ω| <= 1.5``) are the
variable bounds; the cycle's limits ``v_max = f_v(·)``, ``ω_max = f_ω(·)`` are
**entries of the parameter vector** and enter as constraints
``v_k <= v_max``, ``−ω_max <= ω_k <= ω_max``, so changing them never rebuilds
the solver. Acceleration limits bound ``v_k − v_{k−1}`` and ``ω_k − ω_{k−1}``
with ``u_{−1}`` the current command (a parameter). When the limits drop below
the current speed (threat appears), the limit wins over the deceleration
bound: ``u_{−1}`` is clipped into the new limits first, so the problem stays
feasible and the robot obeys ``f_v`` from the very next command.

Solver: chosen by measurement (closed loop on the bench paths, 2-core machine
under load ~11): ``sqpmethod`` + ``osqp`` median 0.73 ms, no fallbacks, worst
0.3 s; ``sqpmethod`` + ``qrqp`` median 0.45 ms but it stalls in corners (3 % of
cycles fall back, worst 1.6 s); ``nlpsol`` + ``ipopt`` 3–5 ms; ``fatrop`` rejects
the problem (the rate constraints couple consecutive controls; it would need the
previous control in the state). The solver is warm-started from the shifted
previous solution; when it fails, the same problem is solved once by ``ipopt``
(also built once). All are CasADi ``nlpsol`` on expanded SX.
"""
from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass

import numpy as np

from encomp import _validate as V
from encomp.errors import ConfigError, InputError
from encomp.geometry import wrap_angle
from encomp.control.path import ReferencePath

__all__ = ["MpcConfig", "MpcStatus", "MpcResult", "MpcController"]

_FAR_M = 1.0e4

#: tracking weights: the position error dominates, the heading term keeps the robot aligned
#: through corners, the terminal term pulls the end of the horizon onto the path
Q_POS = 10.0
Q_YAW = 1.0
Q_TERMINAL = 20.0
#: control weights: speed towards the reference, little yaw rate, smooth changes (Δv, Δω)
R_V = 1.0
R_OMEGA = 0.05
R_DV = 0.5
R_DOMEGA = 0.2
#: obstacle points the clearance penalty sees, the nearest ones (they are solver parameters, so
#: their number is fixed when the solver is built)
MAX_OBSTACLES = 8
#: the clearance penalty acts within this distance of an obstacle point, m: twice the safety
#: supervisor's robot radius (0.4 m), so the prediction keeps clear of the collision check
SAFE_DISTANCE_M = 0.8
#: weight of the clearance penalty: large against the tracking terms, so the robot leaves the
#: path to pass a post beside it
W_CLEAR = 200.0
#: SQP iterations per cycle: bounds the cycle's time; an unconverged but feasible iterate is
#: ``ACCEPTABLE``, anything worse goes to the ipopt fallback
MAX_ITER = 20


class MpcStatus(str, enum.Enum):
    OK = "ok"                  #: solver converged
    FALLBACK_OK = "fallback_ok"  #: primary solver failed, the fallback converged
    ACCEPTABLE = "acceptable"  #: stopped early (iteration limit, tiny step) at a feasible iterate (violation < 1e-4)
    INFEASIBLE = "infeasible"  #: solver reported infeasibility (or an infeasible iterate)
    FAILED = "failed"          #: solver error / NaN


@dataclass(frozen=True)
class MpcConfig:
    """MPC settings (see module docstring for the cost, constraints and solvers).

    Attributes:
        horizon_steps, dt_s: ``N`` intervals of ``dt_s`` s (the prediction horizon).
        v_robot_max_mps, omega_robot_max_radps: the robot's speed and yaw-rate box.
        accel_max_mps2, alpha_max_radps2: the robot's acceleration limits.
        v_nominal_mps: reference speed along the path (capped by the cycle's ``f_v``).
        qp_solver: the SQP's QP solver, ``"osqp"`` (default) or ``"qrqp"`` (timed against it by
            ``encomp bench``; it stalls in corners, module doc).

    Raises:
        ConfigError: a field out of range or an unknown ``qp_solver``.
    """

    horizon_steps: int = 20
    dt_s: float = 0.1
    v_robot_max_mps: float = 2.0
    omega_robot_max_radps: float = 1.5
    accel_max_mps2: float = 1.0
    alpha_max_radps2: float = 3.0
    v_nominal_mps: float = 1.0
    qp_solver: str = "osqp"

    def __post_init__(self) -> None:
        V.check_fields(
            self, horizon_steps=V.positive_int, dt_s=V.positive, v_robot_max_mps=V.positive,
            omega_robot_max_radps=V.positive, accel_max_mps2=V.positive, alpha_max_radps2=V.positive,
            v_nominal_mps=V.positive,
        )
        if self.qp_solver not in ("osqp", "qrqp"):
            raise ConfigError(f"MpcConfig.qp_solver must be 'osqp' or 'qrqp', got {self.qp_solver!r}")

    @property
    def horizon_s(self) -> float:
        return self.horizon_steps * self.dt_s


@dataclass(frozen=True)
class MpcResult:
    """One MPC cycle.

    Attributes:
        status: see :class:`MpcStatus`.
        command: ``(v_mps, omega_radps)`` to apply now (clipped into the cycle's limits).
        predicted: ``(N+1, 3)`` predicted poses x, y, yaw (world frame), ``predicted[0]`` the current pose.
        controls: ``(N, 2)`` planned (v, ω) exactly as the solver returned them (not clipped).
        reference: ``(N+1, 3)`` reference poses the cost tracked.
        cost: objective value.
        solve_time_ms: wall time of the solver call(s), ms.
        iterations: solver iterations (primary + fallback).
        solver: which solver produced the solution.
        v_max_mps, omega_max_radps: the limits the solve used.
    """

    status: MpcStatus
    command: tuple[float, float]
    predicted: np.ndarray
    controls: np.ndarray
    reference: np.ndarray
    cost: float
    solve_time_ms: float
    iterations: int
    solver: str
    v_max_mps: float
    omega_max_radps: float
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status in (MpcStatus.OK, MpcStatus.FALLBACK_OK, MpcStatus.ACCEPTABLE)


@dataclass
class _Warm:
    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray


def _build(cfg: MpcConfig, solver: str):
    import casadi as ca

    N, dt, M = cfg.horizon_steps, cfg.dt_s, MAX_OBSTACLES
    xs = ca.SX.sym("x", 3)
    us = ca.SX.sym("u", 2)

    def f(x, u):
        return ca.vertcat(u[0] * ca.cos(x[2]), u[0] * ca.sin(x[2]), u[1])

    k1 = f(xs, us)
    k2 = f(xs + dt / 2 * k1, us)
    k3 = f(xs + dt / 2 * k2, us)
    k4 = f(xs + dt * k3, us)
    F = ca.Function("F", [xs, us], [xs + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])

    # parameters: x0(3) u_prev(2) ref(3(N+1)) vref(N) obstacles(2M) v_max omega_max
    np_ = 3 + 2 + 3 * (N + 1) + N + 2 * M + 2
    P = ca.SX.sym("p", np_)
    x0, u_prev = P[0:3], P[3:5]
    ref = ca.reshape(P[5:5 + 3 * (N + 1)], 3, N + 1)
    o = 5 + 3 * (N + 1)
    vref = P[o:o + N]
    obs = ca.reshape(P[o + N:o + N + 2 * M], 2, M)
    v_max, w_max = P[o + N + 2 * M], P[o + N + 2 * M + 1]

    X = [ca.SX.sym(f"X{k}", 3) for k in range(N + 1)]
    U = [ca.SX.sym(f"U{k}", 2) for k in range(N)]
    w, lbw, ubw = [], [], []
    g, lbg, ubg = [], [], []
    J = 0
    big = 1e6
    for k in range(N + 1):
        w.append(X[k])
        lbw += [-big, -big, -big]
        ubw += [big, big, big]
        if k == N:
            break
        w.append(U[k])
        lbw += [0.0, -cfg.omega_robot_max_radps]
        ubw += [cfg.v_robot_max_mps, cfg.omega_robot_max_radps]
    # stage-wise constraints: initial state, then per stage dynamics + limits + rates
    g.append(X[0] - x0)
    lbg += [0.0] * 3
    ubg += [0.0] * 3
    for k in range(N):
        u_last = u_prev if k == 0 else U[k - 1]
        g.append(F(X[k], U[k]) - X[k + 1])
        lbg += [0.0] * 3
        ubg += [0.0] * 3
        g.append(ca.vertcat(U[k][0] - v_max, U[k][1] - w_max, -U[k][1] - w_max))
        lbg += [-ca.inf] * 3
        ubg += [0.0] * 3
        g.append(U[k] - u_last)
        lbg += [-cfg.accel_max_mps2 * dt, -cfg.alpha_max_radps2 * dt]
        ubg += [cfg.accel_max_mps2 * dt, cfg.alpha_max_radps2 * dt]
        du = U[k] - u_last
        J += R_V * (U[k][0] - vref[k]) ** 2 + R_OMEGA * U[k][1] ** 2
        J += R_DV * du[0] ** 2 + R_DOMEGA * du[1] ** 2
        xn = X[k + 1]
        e = xn[0:2] - ref[0:2, k + 1]
        qp = Q_TERMINAL if k == N - 1 else Q_POS
        J += qp * ca.dot(e, e) + Q_YAW * (xn[2] - ref[2, k + 1]) ** 2
        d = ca.sqrt((obs[0, :] - xn[0]) ** 2 + (obs[1, :] - xn[1]) ** 2 + 1e-6)
        pen = ca.fmax(0, SAFE_DISTANCE_M - d)
        J += W_CLEAR * ca.sumsqr(pen)
    nlp = {"x": ca.vertcat(*w), "p": P, "f": J, "g": ca.vertcat(*g)}
    if solver == "sqpmethod":
        if cfg.qp_solver == "osqp":
            qp_opts = {"osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "max_iter": 2000, "polish": True},
                       "error_on_fail": False}
        else:
            qp_opts = {"print_iter": False, "print_header": False, "error_on_fail": False}
        opts = {"qpsol": cfg.qp_solver, "qpsol_options": qp_opts,
                "print_header": False, "print_iteration": False, "print_time": False, "print_status": False,
                "max_iter": MAX_ITER, "expand": True, "error_on_fail": False,
                "tol_pr": 1e-6, "tol_du": 1e-4,
                # the exact Hessian is indefinite near obstacles (clearance penalty): without
                # regularization OSQP rejects the KKT matrix ("not quasidefinite") and casadi
                # dumps the whole QP to stdout on every such cycle
                "convexify_strategy": "regularize", "convexify_margin": 1e-6}
        S = ca.nlpsol("mpc_sqp", "sqpmethod", nlp, opts)
    else:
        opts = {"expand": True, "print_time": False, "error_on_fail": False,
                "ipopt": {"print_level": 0, "sb": "yes", "max_iter": 200, "warm_start_init_point": "yes",
                          "tol": 1e-6}}
        S = ca.nlpsol("mpc_ipopt", "ipopt", nlp, opts)
    return S, np.array(lbw), np.array(ubw), np.array(lbg, dtype=float), np.array(ubg, dtype=float), np_


class MpcController:
    """Warm-started MPC; build once, call :meth:`solve` every cycle.

    ``solve`` never raises on solver trouble: it returns a result whose status
    says what happened. It raises :class:`InputError` for malformed inputs
    (NaN pose, bad limits), which the :class:`~encomp.control.supervisor.SafetySupervisor`
    turns into a safe stop.
    """

    def __init__(self, config: MpcConfig = MpcConfig()):
        if not isinstance(config, MpcConfig):
            raise ConfigError(f"config must be an MpcConfig, got {type(config).__name__}")
        self.config = config
        self._solver, self._lbw, self._ubw, self._lbg, self._ubg, self._np = _build(config, "sqpmethod")
        self._fallback = _build(config, "ipopt")[0]
        self._warm: _Warm | None = None
        self._s_progress = 0.0
        self._path_xy: np.ndarray | None = None  # waypoints the progress refers to
        self.n_solves = 0
        self.n_fallbacks = 0

    def reset(self) -> None:
        """Forget the warm start and path progress (new path or teleport)."""
        self._warm = None
        self._s_progress = 0.0
        self._path_xy = None

    # -- reference --------------------------------------------------------------------
    def reference(self, path: ReferencePath, pose: np.ndarray, v_cap: float) -> tuple[np.ndarray, np.ndarray]:
        """``(N+1, 3)`` reference poses and ``(N,)`` reference speeds from the robot's projection on.

        Progress is monotone along the path (no jumping back across loops) and is kept
        while the path's waypoints stay the same (the same path rebuilt as a new
        :class:`ReferencePath` each cycle continues where it was); the reference heading is unwrapped around the robot's heading; speeds ramp
        to zero at the path end under the deceleration limit.
        """
        cfg = self.config
        N, dt = cfg.horizon_steps, cfg.dt_s
        if self._path_xy is None or self._path_xy.shape != path.xy.shape or not np.array_equal(self._path_xy, path.xy):
            self._path_xy = path.xy.copy()
            self._s_progress = 0.0
        # search a window ahead of the last progress point
        s0 = path.project(pose[:2], s_min=self._s_progress, s_max=self._s_progress + 5.0 + 2 * v_cap * cfg.horizon_s)
        self._s_progress = max(self._s_progress, s0)
        s0 = self._s_progress
        s = np.empty(N + 1)
        vref = np.empty(N)
        s[0] = s0
        for k in range(N):
            remaining = path.length_m - s[k]
            vk = min(v_cap, math.sqrt(max(0.0, 2.0 * cfg.accel_max_mps2 * 0.5 * remaining)))
            vref[k] = vk
            s[k + 1] = min(path.length_m, s[k] + vk * dt)
        xy = path.point(s)
        yaw = path.heading(s)
        yaw_u = np.empty_like(yaw)
        yaw_u[0] = pose[2] + wrap_angle(yaw[0] - pose[2])
        for k in range(1, len(yaw)):
            yaw_u[k] = yaw_u[k - 1] + wrap_angle(yaw[k] - yaw[k - 1])
        return np.column_stack([xy, yaw_u]), vref

    # -- solve ------------------------------------------------------------------------
    def solve(self, pose, path: ReferencePath, *, v_max_mps: float, omega_max_radps: float,
              current_command: tuple[float, float] = (0.0, 0.0),
              obstacles_xy_m: np.ndarray | None = None) -> MpcResult:
        """One MPC cycle.

        Args:
            pose: current pose (``Pose2`` or ``(x, y, yaw)``), world frame.
            path: the path to track.
            v_max_mps, omega_max_radps: this cycle's limits, usually ``f_v``/``f_ω``;
                clipped into the robot's box.
            current_command: the (v, ω) being applied now (for the rate limits).
            obstacles_xy_m: ``(K, 2)`` obstacle points; the ``MAX_OBSTACLES`` nearest are used.
        """
        cfg = self.config
        M = MAX_OBSTACLES
        x0 = V.as_float_array("pose", pose.as_array() if hasattr(pose, "as_array") else pose).ravel()
        if x0.shape != (3,) or not np.all(np.isfinite(x0)):
            raise InputError(f"pose must be 3 finite numbers (x, y, yaw), got {pose!r}")
        if not isinstance(path, ReferencePath):
            raise InputError(f"path must be a ReferencePath, got {type(path).__name__}")
        for name, val in (("v_max_mps", v_max_mps), ("omega_max_radps", omega_max_radps)):
            if not (isinstance(val, (int, float, np.floating, np.integer)) and math.isfinite(val) and val >= 0):
                raise InputError(f"{name} must be a finite number >= 0, got {val!r}")
        vmax = float(min(v_max_mps, cfg.v_robot_max_mps))
        wmax = float(min(omega_max_radps, cfg.omega_robot_max_radps))
        u_prev = V.as_float_array("current_command", current_command).ravel()
        if u_prev.shape != (2,) or not np.all(np.isfinite(u_prev)):
            raise InputError(f"current_command must be 2 finite numbers (v, omega), got {current_command!r}")
        u_prev = np.array([np.clip(u_prev[0], 0.0, vmax), np.clip(u_prev[1], -wmax, wmax)])
        obs = np.full((M, 2), _FAR_M)
        if obstacles_xy_m is not None:
            o = V.as_float_array("obstacles_xy_m", obstacles_xy_m)
            if o.ndim != 2 or o.shape[1] != 2:
                raise InputError(f"obstacles_xy_m must have shape (K, 2), got {o.shape}")
            o = o[np.all(np.isfinite(o), axis=1)]
            if len(o):
                order = np.argsort(np.hypot(o[:, 0] - x0[0], o[:, 1] - x0[1]))[:M]
                obs[:len(order)] = o[order]
        x0 = x0.copy()
        x0[2] = float(wrap_angle(x0[2]))
        ref, vref = self.reference(path, x0, min(cfg.v_nominal_mps, vmax))
        p = np.concatenate([x0, u_prev, ref.ravel(), vref, obs.ravel(), [vmax, wmax]])
        x_init, lam_x, lam_g = self._initial_guess(x0, ref, vref)
        t0 = time.perf_counter()
        sol, status, iters, name, msg = self._call(self._solver, "sqpmethod", x_init, lam_x, lam_g, p)
        if status not in (MpcStatus.OK, MpcStatus.ACCEPTABLE):
            self.n_fallbacks += 1
            sol2, st2, it2, _, msg2 = self._call(self._fallback, "ipopt", x_init, None, None, p)
            iters += it2
            if st2 in (MpcStatus.OK, MpcStatus.ACCEPTABLE):
                sol, status, name, msg = sol2, MpcStatus.FALLBACK_OK, "ipopt", f"{msg}; fallback: {msg2}"
            else:
                msg = f"{msg}; fallback: {msg2}"
                status = st2 if st2 == MpcStatus.INFEASIBLE else status
        dt_ms = (time.perf_counter() - t0) * 1e3
        self.n_solves += 1
        return self._result(sol, status, iters, name, msg, dt_ms, ref, vmax, wmax, x0)

    def _initial_guess(self, x0, ref, vref):
        cfg = self.config
        N = cfg.horizon_steps
        nx = 5 * N + 3
        if self._warm is not None and len(self._warm.x) == nx:
            w = self._warm.x.copy()
            # shift one stage: stage k <- stage k+1; last stage repeated
            z = w[:5 * N].reshape(N, 5)
            xN = w[5 * N:]
            z_new = np.vstack([z[1:], np.concatenate([xN, z[-1, 3:]])])
            w = np.concatenate([z_new.ravel(), xN])
            w[0:3] = x0
            return w, self._warm.lam_x, self._warm.lam_g
        z = np.zeros((N, 5))
        z[:, 0:3] = ref[:-1]
        z[:, 3] = vref
        return np.concatenate([z.ravel(), ref[-1]]), None, None

    def _call(self, S, name, x_init, lam_x, lam_g, p):
        args = dict(x0=x_init, p=p, lbx=self._lbw, ubx=self._ubw, lbg=self._lbg, ubg=self._ubg)
        if lam_x is not None:
            args["lam_x0"] = lam_x
            args["lam_g0"] = lam_g
        try:
            sol = S(**args)
        except Exception as exc:  # CasADi raises RuntimeError on internal failures
            return None, MpcStatus.FAILED, 0, name, f"{name}: {exc}"
        st = S.stats()
        ret = str(st.get("return_status", ""))
        iters = int(st.get("iter_count", 0) or 0)
        xs = np.asarray(sol["x"]).ravel()
        if not np.all(np.isfinite(xs)):
            return None, MpcStatus.FAILED, iters, name, f"{name}: non-finite solution ({ret})"
        if st.get("success", False):
            return sol, MpcStatus.OK, iters, name, ret
        low = ret.lower()
        if "infeasib" in low:
            return sol, MpcStatus.INFEASIBLE, iters, name, ret
        if "maximum" in low or "max_iter" in low or "iterations" in low or "too_small" in low:
            g = np.asarray(sol["g"]).ravel()
            viol = float(np.max(np.concatenate([self._lbg - g, g - self._ubg, [0.0]])))
            if viol < 1e-4:
                return sol, MpcStatus.ACCEPTABLE, iters, name, ret
            return sol, MpcStatus.INFEASIBLE, iters, name, f"{ret} (constraint violation {viol:.2e})"
        return sol, MpcStatus.FAILED, iters, name, ret

    def _result(self, sol, status, iters, name, msg, dt_ms, ref, vmax, wmax, x0) -> MpcResult:
        N = self.config.horizon_steps
        if sol is None or status in (MpcStatus.FAILED,):
            self._warm = None
            pred = np.repeat(x0[None], N + 1, axis=0)
            return MpcResult(status, (0.0, 0.0), pred, np.zeros((N, 2)), ref, math.inf, dt_ms, iters, name,
                             vmax, wmax, msg)
        w = np.asarray(sol["x"]).ravel()
        z = w[:5 * N].reshape(N, 5)
        pred = np.vstack([z[:, 0:3], w[5 * N:][None]])
        controls = z[:, 3:5].copy()
        if status != MpcStatus.INFEASIBLE:
            self._warm = _Warm(w, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
        else:
            self._warm = None
        cmd = (float(np.clip(controls[0, 0], 0.0, vmax)), float(np.clip(controls[0, 1], -wmax, wmax)))
        return MpcResult(status, cmd, pred, controls, ref, float(sol["f"]), dt_ms, iters, name, vmax, wmax, msg)
