"""Localization figures, reproducible: ``encomp loc-eval`` (evaluation layer).

GPS drive (``gps_figures``): the weaving 200 m drive through ``encomp.sim`` (open
flat world, 1 m/s, 10 Hz odometry with the simulator's per-run scale error and
gyro bias, GPS 1 Hz σ 2 m with 2 % random loss; :func:`encomp.evaluation.drives.sim_gps_drive`),
one run per seed without and one with a GPS outage ``[80, 140)`` s (60 s).
Per seed:

* ``ate_online_m``: RMSE of the estimate available at each step (what
  ``Localizer.update`` returned then) against the true pose, no alignment;
  ``ate_smoothed_m`` the same for ``Localizer.trajectory()`` at the end;
  ``ate_dead_reckoning_m`` for integrated odometry; ``ate_batch_m`` for the
  full-batch (offline) smoothing of the whole drive with the same factors
  (:func:`encomp.evaluation.drives.batch_smooth`, the "final estimate"; about 3 s a run);
  ``ate_online_predicted_m``: ``sqrt(mean(trace Σ_xy))`` over the run, the online
  RMS error the localizer's own covariance predicts (with the simulator's noise
  model in the config it is the Bayesian bound on the online error, see
  :mod:`encomp.localization.isam`); ``yaw_err_median_deg`` /
  ``yaw_err_p95_deg``: median and 95th percentile of the online heading error
  ``|wrap(yaw_est − yaw_true)|`` over the no-dropout run (the Navigator fuses
  scans with this heading, so it matters as much as the position error).
* dropout: ``error_before_m`` (RMS error over the 30 s before the outage),
  ``dropout_peak_m`` (largest error during it), ``error_at_return_m`` (error at
  the step GPS comes back), ``sigma_at_return_m`` (reported σ there),
  ``recovery_s``: seconds after GPS returns until the online error is below
  ``recovery_bound_m`` (default 1.0 m, twice the ATE target) and stays below it
  for 10 s (0 when it never left the bound); ``recovery_rel_s``: the same but
  "within 0.25 m of the same seed's no-dropout estimate";
  ``recovery_band_s``: the same with the bound ``max(recovery_bound_m, 95th
  percentile of the seed's no-dropout online error)`` (for seeds whose normal
  error already exceeds the fixed bound).
* ``update_ms_median`` / ``update_ms_p95``: ``Localizer.update`` wall time
  (covariance included) over steps 1000 to the end of the no-dropout run;
  ``n_resets``: smoother restarts in both runs (0 expected).

Courtyard drive with LiDAR (``scan_figures``, ``encomp loc-eval --scan-match``): the
same weaving drive through a structured world (:func:`encomp.evaluation.drives.courtyard_scenario`:
buildings and walls around it, clutter beside the route) with a VLP-32C scan every
1 s matched by ICP to the previous one as the Navigator does
(:func:`encomp.evaluation.drives.sim_scan_drive`). The same figures, prefixed
``odom_gps_`` (the identical data without the ICP factors) and ``scan_`` (with
them, sigmas ``(1 m, 1 m, 0.004 rad)`` as in ``PoseTrackerConfig.scan_match_sigmas`` before the translation sigmas);
the dropout twin is the same run with the outage's fixes removed. ``icp_err_rms_*``:
the accepted ICP matches' RMS error against the true relative poses (body frame of
the older keyframe), to set against those sigmas. A separate figure:
the GPS + odometry figure above is the open-world drive.

Plaza (``plaza_figures``): the CMU Plaza1 log (odometry + ranges to 4 beacons)
through :func:`encomp.localization.datasets.localize_plaza`: online and smoothed
ATE, update time median over steps 1000–2000 and over the last 1000 steps.

Summaries are medians (and maxima) over seeds. Timings on a loaded machine are inflated.
"""
from __future__ import annotations

import math
import time

import numpy as np

from encomp.evaluation.drives import (batch_smooth, mask_gps, relative_errors, run_gps_drive, sim_gps_drive,
                                 sim_scan_drive)
from encomp.geometry import wrap_angle
from encomp.localization import LocalizerConfig

OUTAGE_S = (80.0, 140.0)


def sim_matched_config(base: LocalizerConfig | None = None) -> LocalizerConfig:
    """``base`` with the noise model of ``encomp.sim``'s default sensors (``SensorConfig``, 10 Hz).

    Odometry per step: ``dx`` σ = ``odom_v_sigma_mps · dt``, ``dyaw`` σ =
    ``odom_omega_sigma_radps · dt`` (white, as the simulator draws them), ``dy`` σ
    a quarter of ``dx``'s (the simulator has no lateral slip: ``dy`` only follows
    the arc); calibration prior ``(odom_scale_sigma, odom_scale_sigma,
    odom_bias_sigma_radps)`` (a per-run draw in the simulator), a negligible random
    walk (the simulator's calibration is constant); GPS ``gps_sigma_m`` with no
    robust kernel (its noise is Gaussian). With this config the localizer's
    covariance is the Bayesian error of the online estimate for these sensors, so
    ``ate_online_predicted_m`` is the bound no online estimator of the same data
    beats on average.
    """
    import dataclasses

    from encomp.sim.simulator import SensorConfig, SimConfig

    s, dt = SensorConfig(), SimConfig().dt_s
    dx = s.odom_v_sigma_mps * dt
    return dataclasses.replace(
        base or LocalizerConfig(), odom_sigmas=(dx, 0.25 * dx, s.odom_omega_sigma_radps * dt),
        calibration_prior_sigmas=(s.odom_scale_sigma, s.odom_scale_sigma, s.odom_bias_sigma_radps),
        calibration_walk_sigmas=(1e-7, 1e-7, 1e-8), gps_sigma_m=s.gps_sigma_m, gps_kernel="none")


def _recovery(t: np.ndarray, gap: np.ndarray, t_return: float, bound: float, hold_s: float = 10.0) -> float:
    dt = float(t[1] - t[0])
    n_hold = int(round(hold_s / dt))
    for i in np.nonzero(t >= t_return)[0]:
        if np.all(gap[i:i + n_hold] < bound):
            return float(t[i] - t_return)
    return float("nan")


def yaw_errors_deg(online: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``|wrap(yaw_est − yaw_true)|`` per step, degrees; ``online``, ``truth`` ``(N, 3)`` poses."""
    d = np.asarray(online, dtype=float)[:, 2] - np.asarray(truth, dtype=float)[:, 2]
    return np.degrees(np.abs(wrap_angle(d)))


def _figures(d, d2, config: LocalizerConfig | None, recovery_bound_m: float,
             relative: np.ndarray | None = None) -> dict[str, float]:
    """Figures of one drive ``d`` and its dropout twin ``d2`` (see module docstring)."""
    from encomp.localization import ate_rmse

    r = run_gps_drive(d, config, relative=relative)
    batch = batch_smooth(d, config, initial=r.online, relative=relative)
    r2 = run_gps_drive(d2, config, relative=relative)
    t = d2.t_s
    e2 = r2.errors_m
    i_ret = int(np.nonzero(t >= OUTAGE_S[1])[0][0])
    before = e2[(t >= OUTAGE_S[0] - 30.0) & (t < OUTAGE_S[0])]
    rel = np.hypot(*(r2.online[:, :2] - r.online[:, :2]).T)
    ms = r.update_ms[1000:]
    yaw = yaw_errors_deg(r.online, d.truth)
    return {
        "ate_online_m": r.ate_online_m, "ate_smoothed_m": r.ate_smoothed_m,
        "ate_batch_m": ate_rmse(batch, d.truth).rmse_m,
        "ate_online_predicted_m": float(np.sqrt(np.mean(r.pos_var_m2))),
        "ate_dead_reckoning_m": r.ate_dead_reckoning_m,
        "yaw_err_median_deg": float(np.median(yaw)), "yaw_err_p95_deg": float(np.percentile(yaw, 95)),
        "dropout_ate_online_m": r2.ate_online_m,
        "error_before_m": float(np.sqrt(np.mean(before ** 2))),
        "dropout_peak_m": float(e2[(t >= OUTAGE_S[0]) & (t < OUTAGE_S[1])].max()),
        "error_at_return_m": float(e2[i_ret]), "sigma_at_return_m": float(r2.sigma_xy_m[i_ret - 1]),
        "recovery_s": _recovery(t, e2, OUTAGE_S[1], recovery_bound_m),
        "recovery_rel_s": _recovery(t, rel, OUTAGE_S[1], 0.25),
        "recovery_band_s": _recovery(t, e2, OUTAGE_S[1], max(recovery_bound_m, float(np.percentile(r.errors_m, 95)))),
        "update_ms_median": float(np.median(ms)), "update_ms_p95": float(np.percentile(ms, 95)),
        "n_resets": float(r.n_resets + r2.n_resets),
    }


def gps_seed(seed: int, config: LocalizerConfig | None = None, recovery_bound_m: float = 1.0) -> dict[str, float]:
    """Figures of one seed of the open-world GPS drive (see module docstring)."""
    return _figures(sim_gps_drive(seed), sim_gps_drive(seed, outages_s=(OUTAGE_S,)), config, recovery_bound_m)


def scan_seed(seed: int, config: LocalizerConfig | None = None, recovery_bound_m: float = 1.0) -> dict[str, float]:
    """Figures of one seed of the courtyard drive: ``odom_gps_*`` without, ``scan_*`` with the ICP factors."""
    sd = sim_scan_drive(seed)
    d2 = mask_gps(sd.drive, (OUTAGE_S,))
    out = {f"odom_gps_{k}": v for k, v in _figures(sd.drive, d2, config, recovery_bound_m).items()}
    out.update({f"scan_{k}": v for k, v in _figures(sd.drive, d2, config, recovery_bound_m, sd.relative).items()})
    out["scan_factors"] = float(len(sd.relative))
    if len(sd.relative):
        e = relative_errors(sd.drive, sd.relative)
        out["icp_err_rms_x_m"], out["icp_err_rms_y_m"] = (float(v) for v in np.sqrt(np.mean(e[:, :2] ** 2, axis=0)))
        out["icp_err_rms_yaw_deg"] = float(np.degrees(np.sqrt(np.mean(e[:, 2] ** 2))))
    out["scan_attempts"] = float(sd.n_attempts)
    return out


def _summary(per: dict, recovery_key: str, recovery_bound_m: float) -> dict:
    keys = next(iter(per.values())).keys()
    med = {k: float(np.nanmedian([p[k] for p in per.values()])) for k in keys}
    mx = {k: float(np.nanmax([p[k] for p in per.values()])) for k in keys}
    n_unrecovered = sum(1 for p in per.values() if math.isnan(p[recovery_key]))
    return {"seeds": list(per), "per_seed": per, "median": med, "max": mx, "n_unrecovered": n_unrecovered,
            "recovery_bound_m": recovery_bound_m}


def scan_figures(seeds: range | list[int], config: LocalizerConfig | None = None,
                 recovery_bound_m: float = 1.0, progress=None) -> dict:
    """:func:`scan_seed` per seed and the medians / maxima over ``seeds`` (``n_unrecovered``: with scan matching)."""
    per = {}
    for s in seeds:
        t0 = time.perf_counter()
        per[int(s)] = scan_seed(int(s), config, recovery_bound_m)
        if progress is not None:
            progress(int(s), per[int(s)], time.perf_counter() - t0)
    return _summary(per, "scan_recovery_s", recovery_bound_m)


def gps_figures(seeds: range | list[int], config: LocalizerConfig | None = None,
                recovery_bound_m: float = 1.0, progress=None) -> dict:
    """Per-seed figures and their medians / maxima over ``seeds``."""
    per = {}
    for s in seeds:
        t0 = time.perf_counter()
        per[int(s)] = gps_seed(int(s), config, recovery_bound_m)
        if progress is not None:
            progress(int(s), per[int(s)], time.perf_counter() - t0)
    return _summary(per, "recovery_s", recovery_bound_m)


def plaza_figures(name: str = "Plaza1", max_steps: int | None = None, config: LocalizerConfig | None = None) -> dict:
    """Plaza ATE and update times (empty dict when gtsam's data file is absent)."""
    from encomp.localization import ate_rmse, load_plaza, plaza_path
    from encomp.localization.datasets import localize_plaza

    path = plaza_path(name)
    if path is None:
        return {}
    d = load_plaza(path)
    t0 = time.perf_counter()
    run = localize_plaza(d, config, max_steps=max_steps)
    n = len(run.update_ms)
    return {
        "steps": n, "ranges": run.n_ranges,
        "ate_online_m": ate_rmse(run.online, run.truth).rmse_m,
        "ate_smoothed_m": ate_rmse(run.smoothed, run.truth).rmse_m,
        "ate_dead_reckoning_m": ate_rmse(d.dead_reckoning[: n + 1, 1:3], d.truth[: n + 1, 1:3]).rmse_m,
        "update_ms_median_1000_2000": float(np.median(run.update_ms[1000:2000])) if n > 1000 else float("nan"),
        "update_ms_median_last_1000": float(np.median(run.update_ms[-1000:])),
        "update_ms_p95_last_1000": float(np.percentile(run.update_ms[-1000:], 95)),
        "wall_s": time.perf_counter() - t0,
    }
