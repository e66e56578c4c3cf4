"""Speed figures of the control and localization stages (``encomp bench``).

* ``mpc_ms``: one warm-started MPC solve (sqpmethod + osqp, N = 20, 2 s) while
  tracking the S-curve in closed loop with a perfect unicycle, median;
  ``mpc_qrqp_ms`` the same with qrqp as the QP solver (kept for comparison).
* ``dwa_ms``: one DWA evaluation (9 × 22 samples, 1.5 s arcs, 64 obstacle points).

The localization timings moved to the ``localization`` stage (``localization_ms``).
"""
from __future__ import annotations

import time

import numpy as np

from encomp.bench import median_ms
from encomp.evaluation.drives import reference_paths
from encomp.control import DwaConfig, MpcConfig, MpcController, ReferencePath, dwa_command, unicycle_step


def _mpc_ms(reps: int, qp_solver: str = "osqp") -> float:
    c = MpcController(MpcConfig(qp_solver=qp_solver))
    path = ReferencePath(reference_paths()["s_curve"])
    x = np.array([0.0, 0.0, float(path.heading(0.0))])
    u = (0.0, 0.0)
    times = []
    for k in range(max(reps, 50) + 5):
        t0 = time.perf_counter()
        r = c.solve(x, path, v_max_mps=2.0, omega_max_radps=1.5, current_command=u)
        dt = (time.perf_counter() - t0) * 1e3
        if k >= 5:
            times.append(dt)
        u = r.command
        x = unicycle_step(x, *u, 0.1)
    return float(np.median(times))


def _dwa_ms(reps: int, rng: np.random.Generator) -> float:
    obs = rng.uniform(-5, 5, (64, 2))
    cfg = DwaConfig()
    return median_ms(lambda: dwa_command((0.0, 0.0, 0.0), (1.0, 0.0), (5.0, 0.0), obs, v_max_mps=2.0,
                                         omega_max_radps=1.5, config=cfg), reps)


def run(reps: int, rng: np.random.Generator) -> dict[str, float]:
    return {"mpc_ms": _mpc_ms(reps), "mpc_qrqp_ms": _mpc_ms(reps, "qrqp"), "dwa_ms": _dwa_ms(reps, rng)}
