"""Localization as the Navigator runs it, on the scenario worlds (``encomp loc-eval --scenarios``; top layer).

The drive: out along the scenario's reference route (``[reference] covert_route``:
start → route → goal) and back the same way to the start, about 230 m on the three
scenarios, at 1 m/s (``ROUTE_SPEED_MPS``). The commands come from a pure-pursuit
driver on the *true* pose (:func:`drive_commands`; an oracle driver: what is measured
is the localization, not the control), so the true trajectory is the same for every
seed and every localizer variant; the simulator stops the drive with an error if it
ever collides. Seeds change the sensors only: the per-run odometry scale error and
gyro bias, the white odometry noise, GPS (1 Hz, σ 2 m, 2 % random loss) and the
LiDAR noise, all from ``encomp.sim.Simulator``'s defaults.

Localization is the Navigator's own part, not a copy: each variant is a
:class:`~encomp.localization.PoseTracker` (the Navigator's ``NavigatorConfig().pose``
apart from what the variant names), ``reset`` on the scenario's start, and fed the
simulator's :class:`~encomp.types.Observation` every 10 Hz cycle (odometry, scan
matching against the last keyframe every ``scan_match_period_s``, GPS, iSAM2
update, the navigation pose), as :class:`encomp.evaluation.collect.LogReplay` does. A LiDAR
scan is taken every ``SCAN_EVERY`` cycles (1 s: the Navigator matches one keyframe
per second; perception, planning and control are not run). Two probes on the
localizer record what it does without changing it: each ``update``'s
``LocalizationEstimate.update_ms`` and each accepted scan-matching factor
``(i, j, dx, dy, dyaw)``.

Each variant runs twice in lockstep on the same observations: as is, and with GPS
removed in ``OUTAGE_S`` = [80, 140) s (the 60 s dropout; the simulator draws the GPS
noise whether or not a fix is delivered, so the rest of both runs is the same data).

Figures per seed and variant (:func:`run_figures`): ``ate_online_m`` (RMSE of the
localizer's estimate at each cycle against the true pose, no alignment),
``ate_nav_m`` (the same for the navigation pose the map and the controller use),
``ate_online_predicted_m`` (``sqrt(mean(trace Σ_xy))``: the RMS error the localizer's
own covariance predicts; with ``sim_noise`` it is the Bayesian bound of those sensors),
yaw error median / p95 (deg), the dropout figures (``error_before_m``: RMS over the
30 s before it; ``dropout_peak_m``: largest error during it; ``error_at_60s_m``:
error when GPS returns; ``sigma_at_return_m``: the localizer's σ then;
``recovery_s``: :func:`encomp.evaluation.loc_eval._recovery` with the 1 m bound held
10 s, 0 when the error never left the bound, NaN when it never recovered;
``recovery_band_s``: the same with the bound ``max(1 m, 95th percentile of the
seed's no-dropout error)``), ``update_ms_median`` (the iSAM2 update, the figure
``localization_scan_ms`` of ``encomp bench`` measures on synthetic factors),
``localize_keyframe_ms_median`` (the whole ``PoseTracker.update`` on keyframe cycles: ICP +
update), ``n_scan_factors``, ``n_resets``. ICP accuracy (:func:`icp_errors`): the
accepted factors of the no-dropout run against the true relative poses (body frame
of the older keyframe): RMS, median and 95th percentile of ``|error|`` in x, y
(m) and yaw (deg), and the translation scale ``Σ dx_icp / Σ dx_true − 1``.

The measured figures, with their commands and commits, are in ``docs/results/``.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np


OUTAGE_S = (80.0, 140.0)
ROUTE_SPEED_MPS = 1.0
#: a scan every this many 10 Hz cycles (the Navigator's keyframe period, 1 s, is a multiple of it)
SCAN_EVERY = 10
WORLDS = ("urban", "forest", "mixed")


@dataclass(frozen=True)
class LocVariant:
    """A localization variant: the Navigator's ``PoseTrackerConfig`` apart from these.

    ``scan_match`` False sets ``scan_match_period_s = 0`` (GPS + odometry only);
    ``sigmas`` None keeps ``PoseTrackerConfig.scan_match_sigmas``; ``kernel`` /
    ``kernel_k`` set ``LocalizerConfig.relative_kernel`` / ``relative_kernel_k``.
    """

    name: str
    scan_match: bool = True
    sigmas: tuple[float, float, float] | None = None
    kernel: str = "none"
    kernel_k: float = 1.345
    #: the localizer's noise model set to the simulator's sensors
    #: (:func:`encomp.evaluation.loc_eval.sim_matched_config`): its covariance is then the Bayesian bound
    sim_noise: bool = False
    #: further ``PoseTrackerConfig`` fields, ``((name, value), ...)``
    pose: tuple = ()

    def pose_config(self, base=None):
        """The :class:`~encomp.localization.PoseTrackerConfig` of this variant (``base``: the Navigator's)."""
        from encomp.navigator import NavigatorConfig

        cfg = base or NavigatorConfig().pose
        kw = {"scan_match_period_s": cfg.scan_match_period_s if self.scan_match else 0.0}
        if self.sigmas is not None:
            kw["scan_match_sigmas"] = tuple(float(s) for s in self.sigmas)
        loc = cfg.localization
        if self.sim_noise:
            from encomp.evaluation.loc_eval import sim_matched_config

            loc = sim_matched_config(loc)
        if self.kernel != "none" or self.kernel_k != loc.relative_kernel_k:
            loc = replace(loc, relative_kernel=self.kernel, relative_kernel_k=float(self.kernel_k))
        if loc != cfg.localization:
            kw["localization"] = loc
        kw.update(dict(self.pose))
        return replace(cfg, **kw)


#: the system as it runs (Navigator defaults), GPS + odometry only, and GPS + odometry only with the
#: simulator's noise model (its ``ate_online_predicted_m`` is the Bayesian bound of GPS + odometry)
DEFAULT_VARIANTS = (LocVariant("scan"), LocVariant("odom_gps", scan_match=False),
                    LocVariant("odom_gps_sim_noise", scan_match=False, sim_noise=True))
#: opt-in scan-matching factors with sigmas from the measured ICP accuracy, without and with a robust kernel
TIGHT_SIGMAS = (0.05, 0.05, 0.001)
EXTRA_VARIANTS = (LocVariant("scan_tight", sigmas=TIGHT_SIGMAS),
                  LocVariant("scan_tight_huber", sigmas=TIGHT_SIGMAS, kernel="huber", kernel_k=1.345))
#: sigmas at the RMS ICP error measured on urban (x 5.5 cm, y 2.2 cm, yaw 0.126°), without and with Huber
MEASURED_SIGMAS = (0.06, 0.025, 0.0025)
MEASURED_VARIANTS = (LocVariant("scan_meas", sigmas=MEASURED_SIGMAS),
                     LocVariant("scan_meas_huber", sigmas=MEASURED_SIGMAS, kernel="huber", kernel_k=1.345))
#: scan factors constraining yaw only (σ 1 m, 1 m, 0.004 rad)
YAW_ONLY_VARIANTS = (LocVariant("scan_yaw_only", sigmas=(1.0, 1.0, 0.004)),)
VARIANTS = {v.name: v for v in DEFAULT_VARIANTS + EXTRA_VARIANTS + MEASURED_VARIANTS + YAW_ONLY_VARIANTS}


def out_and_back_route(scenario) -> np.ndarray:
    """``(P, 2)`` waypoints: start → ``covert_route`` → goal → the same back to the start.

    Raises ScenarioError when the scenario has no reference route."""
    from encomp.errors import ScenarioError

    if not scenario.covert_route:
        raise ScenarioError(scenario.source, "reference.covert_route",
                            f"scenario {scenario.name!r} has no reference route to drive")
    out = np.array([tuple(scenario.start.xy)] + [tuple(p) for p in scenario.covert_route] + [tuple(scenario.goal_xy)],
                   dtype=float)
    xy = np.vstack([out, out[-2::-1]])
    keep = np.concatenate([[True], np.hypot(*np.diff(xy, axis=0).T) > 1e-9])
    return xy[keep]


def drive_commands(scenario, *, speed_mps: float = ROUTE_SPEED_MPS, lookahead_m: float = 1.0,
                   max_steps: int = 4000) -> np.ndarray:
    """``(K, 2)`` commands ``(v, ω)`` of a pure-pursuit driver on the true pose along :func:`out_and_back_route`.

    Noise-free kinematics of ``encomp.sim.Simulator`` (its sensors do not affect the
    motion), so one command list drives every seed the same way. The driver turns in
    place when the lookahead point is more than 60° off the heading (the U-turn at the
    goal, the sharp corners at the start). Raises RuntimeError on a collision.
    """
    from encomp.control.path import ReferencePath, pure_pursuit
    from encomp.sim.simulator import Simulator

    route = ReferencePath(out_and_back_route(scenario))
    sim = Simulator(scenario, seed=0)
    wmax = sim.config.robot.omega_max_radps
    cmds = []
    s = 0.0  # progress along the route (monotone: the route doubles back on itself)
    for _ in range(max_steps):
        p = sim.pose
        if s >= route.length_m - 0.3 and np.hypot(*(route.point(route.length_m) - p.xy)) < 0.3:
            break
        v, w, s = pure_pursuit(route, p, speed_mps, lookahead_m, s_min_m=s, window_m=4.0,
                               omega_max_radps=min(1.0, wmax))
        st = sim.step(v, w)
        if st.collided:
            raise RuntimeError(f"{scenario.name}: the route drive collided at t={st.t_s:.1f} s near "
                               f"({p.x_m:.1f}, {p.y_m:.1f})")
        cmds.append((v, w))
    else:
        raise RuntimeError(f"{scenario.name}: the route drive did not finish within {max_steps} steps")
    return np.array(cmds, dtype=float)


_COMMANDS: dict = {}


def _cached_commands(scenario) -> np.ndarray:
    key = (scenario.name, scenario.start.as_array().tobytes(), tuple(map(tuple, scenario.covert_route)))
    if key not in _COMMANDS:
        _COMMANDS[key] = drive_commands(scenario)
    return _COMMANDS[key]


class _Probe:
    """Records a localizer's updates and accepted scan factors (the calls pass through unchanged)."""

    def __init__(self, loc):
        self.update_ms: list[float] = []
        self.relative: list[tuple] = []
        self.sigma_xy_m: list[float] = []
        self.pos_var_m2: list[float] = []
        update, add_rel = loc.update, loc.add_relative_pose

        def rec_update(*a, **kw):
            est = update(*a, **kw)
            self.update_ms.append(est.update_ms)
            self.sigma_xy_m.append(est.sigma_xy_m)
            self.pos_var_m2.append(float(est.covariance[0, 0] + est.covariance[1, 1]))
            return est

        def rec_rel(i, j, delta, sigmas):
            add_rel(i, j, delta, sigmas)
            self.relative.append((int(i), int(j), *(float(v) for v in delta)))

        loc.update, loc.add_relative_pose = rec_update, rec_rel


@dataclass
class VariantRun:
    """One variant's navigation pose over a drive: per cycle ``(N+1, 3)`` estimates and timings."""

    online: list = field(default_factory=list)        #: the localizer's estimate (``PoseTracker.estimate``)
    nav: list = field(default_factory=list)           #: the navigation pose (``PoseTracker.pose``)
    localize_ms: list = field(default_factory=list)
    keyframe: list = field(default_factory=list)      #: cycle had a scan
    probe: _Probe | None = None
    n_resets: int = 0
    n_errors: int = 0


@dataclass(frozen=True)
class ScenarioDrive:
    """A scenario drive of one seed: truth ``(N+1, 3)``, times ``(N+1,)``, and per ``(variant, dropout)`` its run."""

    scenario: str
    seed: int
    t_s: np.ndarray
    truth: np.ndarray
    runs: dict   #: (variant name, bool dropout) -> VariantRun
    wall_s: float


def _count_error(run: VariantRun) -> None:
    run.n_errors += 1


def _masked(obs, outage_s):
    from encomp.evaluation.faults import without_gps

    return without_gps(obs) if obs.gps.available and outage_s[0] <= obs.t_s < outage_s[1] else obs


def scenario_drive(name: str, seed: int, variants=DEFAULT_VARIANTS, outage_s=OUTAGE_S,
                   max_steps: int | None = None) -> ScenarioDrive:
    """Drive scenario ``name`` with sensor seed ``seed``; every variant's PoseTracker localizes it (see module docstring).

    ``max_steps``: stop after this many cycles (tests)."""
    from encomp.types import MissionContext, Observation
    from encomp.localization import PoseTracker
    from encomp.sim import load_scenario
    from encomp.sim.simulator import Simulator

    t0 = time.perf_counter()
    scn = load_scenario(name)
    cmds = _cached_commands(scn)
    if max_steps is not None:
        cmds = cmds[:max_steps]
    sim = Simulator(scn, seed=seed)
    ctx = MissionContext.from_scenario(scn, sim.config.dt_s, seed)
    navs = {}
    for v in variants:
        for drop in (False, True):
            run = VariantRun()
            tracker = PoseTracker(v.pose_config(), on_error=lambda stage, exc, run=run: _count_error(run))
            tracker.reset(ctx.start, ctx.dt_s)
            run.probe = _Probe(tracker.localizer)
            navs[(v.name, drop)] = (tracker, run)
    step = sim.last
    t, truth = [], []
    for k in range(len(cmds) + 1):
        scan = sim.scan() if k % SCAN_EVERY == 0 else None
        obs = Observation(step.t_s, step.odom, step.gps, scan, step.detections_xy)
        t.append(step.t_s)
        truth.append(step.pose.as_array())
        for (vname, drop), (nav, run) in navs.items():
            o = _masked(obs, outage_s) if drop else obs
            c0 = time.perf_counter()
            nav.update(o)
            run.localize_ms.append((time.perf_counter() - c0) * 1e3)
            run.keyframe.append(scan is not None)
            run.online.append(nav.estimate.as_array())
            run.nav.append(nav.pose.as_array())
        if k == len(cmds):
            break
        step = sim.step(*cmds[k])
        if step.collided:
            raise RuntimeError(f"{name} seed {seed}: collided at t={step.t_s:.1f} s")
    for nav, run in navs.values():
        run.n_resets = nav.localizer.n_resets
    return ScenarioDrive(scn.name, int(seed), np.array(t), np.array(truth),
                         {k: r for k, (_, r) in navs.items()}, time.perf_counter() - t0)


def icp_errors(truth: np.ndarray, relative) -> dict[str, float]:
    """Accuracy of scan-matching factors ``(i, j, dx, dy, dyaw)`` against the true relative poses."""
    from encomp.evaluation.drives import Drive, relative_errors

    rel = np.asarray(relative, dtype=float).reshape(-1, 5)
    if not len(rel):
        return {"icp_n": 0.0}
    d = Drive(np.arange(len(truth), dtype=float), truth, np.zeros((len(truth) - 1, 3)), np.zeros(0, int),
              np.zeros((0, 2)))
    e = relative_errors(d, rel)
    a = np.abs(e)
    i, j = rel[:, 0].astype(int), rel[:, 1].astype(int)
    c, s = np.cos(truth[i, 2]), np.sin(truth[i, 2])
    dx_true = c * (truth[j, 0] - truth[i, 0]) + s * (truth[j, 1] - truth[i, 1])
    out = {"icp_n": float(len(rel))}
    for col, (key, scale) in enumerate((("x_m", 1.0), ("y_m", 1.0), ("yaw_deg", 180.0 / math.pi))):
        out[f"icp_rms_{key}"] = float(np.sqrt(np.mean(e[:, col] ** 2)) * scale)
        out[f"icp_median_abs_{key}"] = float(np.median(a[:, col]) * scale)
        out[f"icp_p95_abs_{key}"] = float(np.percentile(a[:, col], 95) * scale)
    moving = np.abs(dx_true) > 0.2
    out["icp_scale_err"] = (float(rel[moving, 2].sum() / dx_true[moving].sum() - 1.0) if moving.any()
                            else float("nan"))
    return out


def run_figures(drive: ScenarioDrive, variant: str, recovery_bound_m: float = 1.0,
                outage_s=OUTAGE_S) -> dict[str, float]:
    """The figures of one variant on one drive (see module docstring)."""
    from encomp.evaluation.loc_eval import _recovery, yaw_errors_deg
    from encomp.localization import ate_rmse

    t, truth = drive.t_s, drive.truth
    r, r2 = drive.runs[(variant, False)], drive.runs[(variant, True)]
    on, on2 = np.array(r.online), np.array(r2.online)
    e = np.hypot(*(on[:, :2] - truth[:, :2]).T)
    e2 = np.hypot(*(on2[:, :2] - truth[:, :2]).T)
    i_ret = int(np.nonzero(t >= outage_s[1])[0][0])
    before = e2[(t >= outage_s[0] - 30.0) & (t < outage_s[0])]
    yaw = yaw_errors_deg(on, truth)
    nav_yaw = yaw_errors_deg(np.array(r.nav), truth)
    kf = np.array(r.keyframe, dtype=bool)
    lms = np.array(r.localize_ms)
    out = {
        "ate_online_m": ate_rmse(on, truth).rmse_m,
        "ate_nav_m": ate_rmse(np.array(r.nav), truth).rmse_m,
        # sqrt(mean trace Σ_xy): the online RMS error the localizer's own covariance predicts
        "ate_online_predicted_m": float(np.sqrt(np.mean(r.probe.pos_var_m2))),
        "yaw_err_median_deg": float(np.median(yaw)), "yaw_err_p95_deg": float(np.percentile(yaw, 95)),
        "nav_yaw_err_p95_deg": float(np.percentile(nav_yaw, 95)), "nav_yaw_err_max_deg": float(nav_yaw.max()),
        "dropout_ate_online_m": ate_rmse(on2, truth).rmse_m,
        "error_before_m": float(np.sqrt(np.mean(before ** 2))),
        "dropout_peak_m": float(e2[(t >= outage_s[0]) & (t < outage_s[1])].max()),
        "error_at_60s_m": float(e2[i_ret]),
        # the localizer updates every cycle from 0 on: this is σ at the last cycle without GPS
        "sigma_at_return_m": float(r2.probe.sigma_xy_m[i_ret - 1]),
        "recovery_s": _recovery(t, e2, outage_s[1], recovery_bound_m),
        "recovery_band_s": _recovery(t, e2, outage_s[1], max(recovery_bound_m, float(np.percentile(e, 95)))),
        "update_ms_median": float(np.median(r.probe.update_ms)),
        "localize_keyframe_ms_median": float(np.median(lms[kf])) if kf.any() else float("nan"),
        "n_scan_factors": float(len(r.probe.relative)), "n_keyframes": float(kf.sum()),
        "n_resets": float(r.n_resets + r2.n_resets), "n_errors": float(r.n_errors + r2.n_errors),
        "drive_length_m": float(np.sum(np.hypot(*np.diff(truth[:, :2], axis=0).T))),
        "drive_time_s": float(t[-1]),
    }
    if r.probe.relative:
        out.update(icp_errors(truth, r.probe.relative))
    return out


def scenario_figures(worlds=WORLDS, seeds=range(10), variants=DEFAULT_VARIANTS, recovery_bound_m: float = 1.0,
                     progress=None) -> dict:
    """Per world: per seed and variant :func:`run_figures`; medians and maxima over seeds per variant."""
    out = {}
    for w in worlds:
        per: dict[str, dict[int, dict]] = {v.name: {} for v in variants}
        for s in seeds:
            d = scenario_drive(w, int(s), variants)
            for v in variants:
                per[v.name][int(s)] = run_figures(d, v.name, recovery_bound_m)
            if progress is not None:
                progress(w, int(s), {v.name: per[v.name][int(s)] for v in variants}, d.wall_s)
        out[w] = {}
        for name, rows in per.items():
            keys = next(iter(rows.values())).keys()
            out[w][name] = {
                "seeds": list(rows), "per_seed": rows,
                "median": {k: float(np.nanmedian([p.get(k, np.nan) for p in rows.values()])) for k in keys},
                "max": {k: float(np.nanmax([p.get(k, np.nan) for p in rows.values()])) for k in keys},
                "n_unrecovered": sum(1 for p in rows.values() if math.isnan(p["recovery_s"])),
                "recovery_bound_m": recovery_bound_m,
                "variant": asdict(next(v for v in variants if v.name == name)),
            }
    return out
