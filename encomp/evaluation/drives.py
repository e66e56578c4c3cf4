"""Synthetic drives for the control and localization figures (top layer; shared by bench and tests).

``gps_drive`` makes a 200 m drive at 10 Hz with drifting odometry (1 % scale
error, 0.1 °/s gyro bias, white noise) and 1 Hz GPS (σ = 2 m), optionally with
a GPS dropout window. ``run_gps_drive`` feeds it through the iSAM2 localizer
and reports ATE, dropout growth and recovery.
``sim_gps_drive`` is the same weave through ``encomp.sim`` on an open world;
``sim_scan_drive`` drives it through a structured world (``courtyard_scenario``)
with a LiDAR scan every 1 s matched by ICP as the Navigator does, and
``run_gps_drive(..., relative=...)`` adds those relative-pose factors.
``closed_loop`` runs the MPC (or the supervisor) against a perfect unicycle.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from encomp.control import MpcConfig, ReferencePath, SafetySupervisor, SupervisorConfig, unicycle_step
from encomp.localization import Localizer, LocalizerConfig, ate_rmse
from encomp.localization import batch_smooth as _smooth
from encomp.localization import PoseTrackerConfig


@dataclass(frozen=True)
class Drive:
    t_s: np.ndarray        #: (N+1,)
    truth: np.ndarray      #: (N+1, 3)
    odom: np.ndarray       #: (N, 3) measured body-frame increments
    gps_k: np.ndarray      #: (G,) pose indices with a fix
    gps_xy: np.ndarray     #: (G, 2)


def gps_drive(rng: np.random.Generator, *, length_m: float = 200.0, speed_mps: float = 1.0, dt_s: float = 0.1,
              gps_sigma_m: float = 2.0, gps_period_s: float = 1.0, dropout_s: tuple[float, float] | None = None,
              odom_scale_err: float = 0.01, gyro_bias_radps: float = math.radians(0.1),
              odom_sigma_m: float = 0.005, odom_sigma_rad: float = 0.002) -> Drive:
    n = int(round(length_m / speed_mps / dt_s))
    t = dt_s * np.arange(n + 1)
    w = 0.25 * np.sin(2 * np.pi * t[:-1] / 60.0) + 0.1 * np.sin(2 * np.pi * t[:-1] / 23.0)
    truth = np.zeros((n + 1, 3))
    for k in range(n):
        truth[k + 1] = unicycle_step(truth[k], speed_mps, w[k], dt_s)
    odom = np.empty((n, 3))
    for k in range(n):
        c, s = math.cos(truth[k, 2]), math.sin(truth[k, 2])
        dxw, dyw = truth[k + 1, 0] - truth[k, 0], truth[k + 1, 1] - truth[k, 1]
        dx, dy = c * dxw + s * dyw, -s * dxw + c * dyw
        dth = math.remainder(truth[k + 1, 2] - truth[k, 2], 2 * math.pi)
        odom[k] = (dx * (1 + odom_scale_err) + rng.normal(0, odom_sigma_m),
                   dy + rng.normal(0, odom_sigma_m * 0.5),
                   dth + gyro_bias_radps * dt_s + rng.normal(0, odom_sigma_rad))
    every = int(round(gps_period_s / dt_s))
    ks = np.arange(every, n + 1, every)
    if dropout_s is not None:
        ks = ks[(t[ks] < dropout_s[0]) | (t[ks] >= dropout_s[1])]
    gps = truth[ks, :2] + rng.normal(0, gps_sigma_m, (len(ks), 2))
    return Drive(t, truth, odom, ks, gps)


@dataclass(frozen=True)
class DriveResult:
    ate_online_m: float
    ate_smoothed_m: float
    ate_dead_reckoning_m: float
    errors_m: np.ndarray   #: (N+1,) online position error per step
    online: np.ndarray     #: (N+1, 3) online estimates
    update_ms: np.ndarray
    sigma_xy_m: np.ndarray  #: (N+1,) online sqrt max position variance
    pos_var_m2: np.ndarray | None = None  #: (N+1,) online trace of the xy covariance (0 at the start), m²
    dropout_peak_m: float = float("nan")
    error_before_m: float = float("nan")
    recovery_s: float = float("nan")
    n_resets: int = 0      #: smoother restarts (LocalizationEstimate.n_resets) at the end


def sim_gps_drive(seed: int, *, length_m: float = 200.0, speed_mps: float = 1.0,
                  outages_s: tuple[tuple[float, float], ...] = ()) -> Drive:
    """The same weaving 200 m drive through the simulator (``encomp.sim``) on an open, flat world.

    Odometry and GPS come from ``encomp.sim.Simulator`` with its default sensor
    models (per-run odometry scale error σ 2 %, gyro bias σ 0.005 rad/s, white
    noise; GPS 1 Hz σ 2 m with 2 % random loss) plus the given outages.
    """
    import dataclasses

    from encomp.sim.scenario import parse_scenario
    from encomp.sim.simulator import SimConfig, Simulator

    sc = parse_scenario({
        "name": "open", "seed": seed, "time_limit_s": 10_000.0,
        "world": {"bounds_m": [-300.0, -300.0, 300.0, 300.0]},
        "robot": {"start": [0.0, 0.0, 0.0], "goal": [250.0, 0.0]},
        "threats": [{"position": [290.0, 290.0], "eye_height_m": 1.7, "range_m": 1.0, "fov_deg": 10.0,
                     "detection_time_s": 3.0}],
    })
    cfg = SimConfig()
    cfg = dataclasses.replace(cfg, sensors=dataclasses.replace(cfg.sensors, gps_outages_s=tuple(outages_s)))
    sim = Simulator(sc, seed=seed, config=cfg)
    dt = cfg.dt_s
    n = int(round(length_m / speed_mps / dt))
    t = [0.0]
    truth = [sim.pose.as_array()]
    odom, gk, gxy = [], [], []
    for k in range(n):
        st = sim.step(speed_mps, _weave_omega(k, dt))
        t.append(st.t_s)
        truth.append(st.pose.as_array())
        odom.append(st.odom.delta.as_array())
        if st.gps.available:
            gk.append(k + 1)
            gxy.append(np.asarray(st.gps.xy_m, dtype=float))
    return Drive(np.array(t), np.array(truth), np.array(odom), np.array(gk, dtype=int),
                 np.array(gxy).reshape(-1, 2))


def _weave_omega(k: int, dt: float) -> float:
    return 0.25 * math.sin(2 * math.pi * k * dt / 60.0) + 0.1 * math.sin(2 * math.pi * k * dt / 23.0)


#: the Navigator's scan-matching settings (its ``PoseTrackerConfig`` defaults)
SCAN_MATCH_PERIOD_S = PoseTrackerConfig().scan_match_period_s
SCAN_MATCH_SIGMAS = PoseTrackerConfig().scan_match_sigmas


def courtyard_scenario(seed: int, path_xy: np.ndarray, clearance_m: float = 2.5) -> dict:
    """A structured world around the weaving drive (a scenario dict for ``parse_scenario``).

    The weave loops inside a ~15 × 24 m area. Around it: a courtyard of buildings
    and walls with gaps (about 10–20 m from the route), and trees, boxes, bushes
    and rocks scattered inside wherever they keep ``clearance_m`` from every point
    of ``path_xy`` (so the fixed command sequence never collides). Layout seeded
    by ``seed``.
    """
    rng = np.random.default_rng(10_000 + seed)
    path = np.asarray(path_xy, dtype=float)
    lo, hi = path.min(axis=0) - 9.0, path.max(axis=0) + 9.0
    objs: list[dict] = []

    def clear(c, r):
        return float(np.min(np.hypot(*(path - np.asarray(c)).T))) >= r + clearance_m

    # courtyard sides: buildings and walls with gaps
    for axis in (0, 1):
        for side, edge in ((-1, lo), (1, hi)):
            a0, a1 = lo[1 - axis], hi[1 - axis]
            u = a0 + rng.uniform(0.0, 3.0)
            while u < a1:
                length = float(rng.uniform(4.0, 12.0))
                depth = float(rng.uniform(3.0, 8.0)) if rng.random() < 0.7 else 0.4
                kind = "building" if depth > 1.0 else "wall"
                c = [0.0, 0.0]
                c[1 - axis] = min(u + length / 2, a1)
                c[axis] = float(edge[axis] + side * (depth / 2 + rng.uniform(0.0, 3.0)))
                size = [length, depth] if axis == 1 else [depth, length]
                objs.append({"kind": kind, "center": c, "size": [*size, float(rng.uniform(2.4, 12.0))],
                             "yaw_deg": float(rng.normal(0.0, 3.0))})
                u += length + float(rng.uniform(2.0, 8.0))
    # clutter inside the courtyard, off the route
    for _ in range(400):
        if sum(o["kind"] not in ("building", "wall") for o in objs) >= 30:
            break
        c = rng.uniform(lo, hi)
        kind = str(rng.choice(["tree", "box", "bush", "rock"]))
        if kind == "tree" and clear(c, 0.4):
            objs.append({"kind": "tree", "center": c.tolist(), "trunk_radius_m": float(rng.uniform(0.15, 0.4)),
                         "trunk_height_m": float(rng.uniform(3.0, 7.0)), "canopy_radius_m": float(rng.uniform(1.0, 2.5))})
        elif kind == "box":
            sz = rng.uniform([0.8, 0.8, 0.8], [2.5, 2.5, 2.0])
            if clear(c, 0.5 * float(np.hypot(sz[0], sz[1]))):
                objs.append({"kind": "box", "center": c.tolist(), "size": sz.tolist(),
                             "yaw_deg": float(rng.uniform(0.0, 90.0))})
        elif kind in ("bush", "rock"):
            r = float(rng.uniform(0.4, 1.2))
            if clear(c, r):
                objs.append({"kind": kind, "center": c.tolist(), "radius_m": r, "height_m": float(rng.uniform(0.4, 1.5))})
    return {
        "name": "courtyard", "seed": seed, "time_limit_s": 10_000.0,
        "world": {"bounds_m": [-300.0, -300.0, 300.0, 300.0]},
        "robot": {"start": [0.0, 0.0, 0.0], "goal": [250.0, 0.0]},
        "objects": objs,
        "threats": [{"position": [290.0, 290.0], "eye_height_m": 1.7, "range_m": 1.0, "fov_deg": 10.0,
                     "detection_time_s": 3.0}],
    }


@dataclass(frozen=True)
class ScanDrive:
    """A drive with LiDAR scan matching: the drive and its ICP relative-pose factors.

    ``relative`` rows are ``(i, j, dx_m, dy_m, dyaw_rad)``: pose ``j`` in pose ``i``'s
    frame, from ICP of the scan at ``j`` against the keyframe scan at ``i``.
    """

    drive: Drive
    relative: np.ndarray   #: (M, 5)
    n_attempts: int        #: keyframe pairs tried (accepted: len(relative))


def sim_scan_drive(seed: int, *, length_m: float = 200.0, speed_mps: float = 1.0) -> ScanDrive:
    """The weaving drive of :func:`sim_gps_drive` through :func:`courtyard_scenario`, with LiDAR.

    Every ``SCAN_MATCH_PERIOD_S`` a VLP-32C scan (``encomp.sim``) is matched to
    the previous one as the Navigator does (``_scan_match``:
    :func:`~encomp.localization.scan_match.keyframe_points` and
    :func:`~encomp.localization.scan_match.match_keyframes` with the default
    :class:`~encomp.localization.scan_match.ScanMatchConfig`). The guess is the
    odometry between the two keyframes (the Navigator uses its estimate; ICP
    converges from either). GPS outages are applied afterwards with
    :func:`mask_gps` (the simulator draws the GPS noise whether or not a fix is
    delivered, so the rest of the run is the same).
    """
    from encomp.geometry import Pose2
    from encomp.localization.scan_match import MIN_POINTS, ScanMatchConfig, keyframe_points, match_keyframes
    from encomp.sim.scenario import parse_scenario
    from encomp.sim.simulator import SimConfig, Simulator

    cfg = SimConfig()
    match_cfg = ScanMatchConfig()
    dt = cfg.dt_s
    n = int(round(length_m / speed_mps / dt))
    # the true path depends only on the commands (no collisions): lay the world out around it
    path = sim_gps_drive(seed, length_m=length_m, speed_mps=speed_mps).truth
    sim = Simulator(parse_scenario(courtyard_scenario(seed, path[:, :2])), seed=seed, config=cfg)
    every = int(round(SCAN_MATCH_PERIOD_S / dt))
    t, truth = [0.0], [sim.pose.as_array()]
    odom, gk, gxy, rel = [], [], [], []
    attempts = 0
    key = None  # (index, points, odometry pose)
    for k in range(n + 1):
        if k > 0:
            st = sim.step(speed_mps, _weave_omega(k - 1, dt))
            if st.collided:
                raise RuntimeError(f"courtyard drive collided at step {k} (seed {seed})")
            t.append(st.t_s)
            truth.append(st.pose.as_array())
            odom.append(st.odom.delta.as_array())
            if st.gps.available:
                gk.append(k)
                gxy.append(np.asarray(st.gps.xy_m, dtype=float))
        if k % every:
            continue
        pts = keyframe_points(sim.scan().points_sensor, match_cfg)
        opose = sim.odom_pose
        if key is not None and len(pts) >= MIN_POINTS and len(key[1]) >= MIN_POINTS:
            attempts += 1
            r = match_keyframes(pts, key[1], key[2].inverse().compose(opose), match_cfg)
            if r.accepted:
                rel.append((key[0], k, r.delta.x_m, r.delta.y_m, r.delta.yaw_rad))
        key = (k, pts, Pose2(*opose.as_array()))
    d = Drive(np.array(t), np.array(truth), np.array(odom), np.array(gk, dtype=int), np.array(gxy).reshape(-1, 2))
    return ScanDrive(d, np.array(rel, dtype=float).reshape(-1, 5), attempts)


def relative_from_truth(drive: Drive, every_steps: int = 10, rng: np.random.Generator | None = None,
                        yaw_sigma_rad: float = 0.0005) -> np.ndarray:
    """ICP-like relative-pose rows ``(i, j, dx, dy, dyaw)`` from the true poses every ``every_steps``.

    The yaw carries white noise ``yaw_sigma_rad`` (ICP in the courtyard: 0.03° rms); a
    stand-in for :func:`sim_scan_drive` where a LiDAR simulation is too slow (bench, tests).
    """
    rows = []
    for j in range(every_steps, len(drive.t_s), every_steps):
        a, b = drive.truth[j - every_steps], drive.truth[j]
        c, s = math.cos(a[2]), math.sin(a[2])
        dx, dy = b[0] - a[0], b[1] - a[1]
        dyaw = math.remainder(b[2] - a[2], 2 * math.pi) + (rng.normal(0.0, yaw_sigma_rad) if rng is not None else 0.0)
        rows.append((j - every_steps, j, c * dx + s * dy, -s * dx + c * dy, dyaw))
    return np.array(rows, dtype=float).reshape(-1, 5)


def relative_errors(drive: Drive, relative: np.ndarray) -> np.ndarray:
    """``(M, 3)`` errors ``(dx_m, dy_m, dyaw_rad)`` of relative-pose rows ``(i, j, dx, dy, dyaw)`` against
    the true relative pose of ``drive.truth[j]`` in ``drive.truth[i]``'s frame (yaw wrapped)."""
    rel = np.asarray(relative, dtype=float).reshape(-1, 5)
    i, j = rel[:, 0].astype(int), rel[:, 1].astype(int)
    a, b = drive.truth[i], drive.truth[j]
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    true = np.column_stack([c * dx + s * dy, -s * dx + c * dy, b[:, 2] - a[:, 2]])
    err = rel[:, 2:5] - true
    err[:, 2] = np.remainder(err[:, 2] + math.pi, 2 * math.pi) - math.pi
    return err


def mask_gps(drive: Drive, outages_s: tuple[tuple[float, float], ...]) -> Drive:
    """The same drive without the GPS fixes inside the outages ``[t0, t1)``."""
    tk = drive.t_s[drive.gps_k]
    keep = np.ones(len(tk), dtype=bool)
    for a, b in outages_s:
        keep &= ~((tk >= a) & (tk < b))
    return Drive(drive.t_s, drive.truth, drive.odom, drive.gps_k[keep], drive.gps_xy[keep])


def batch_smooth(drive: Drive, config: LocalizerConfig | None = None, initial: np.ndarray | None = None,
                 relative: np.ndarray | None = None,
                 relative_sigmas: tuple[float, float, float] = SCAN_MATCH_SIGMAS,
                 init_sigmas: tuple[float, float, float] = (0.5, 0.5, 0.05)) -> np.ndarray:
    """Full-batch (offline) smoothing of a whole drive: ``(N+1, 3)`` poses
    (:func:`encomp.localization.batch_smooth` on the drive, the prior on its true start
    with ``init_sigmas`` as :func:`run_gps_drive` uses)."""
    return _smooth(drive.t_s, drive.odom, drive.gps_k, drive.gps_xy, drive.truth[0], config, initial=initial,
                   relative=relative, relative_sigmas=relative_sigmas, prior_sigmas=init_sigmas)


def run_gps_drive(drive: Drive, config: LocalizerConfig | None = None,
                  dropout_s: tuple[float, float] | None = None, normal_band_m: float | None = None,
                  baseline: "DriveResult | None" = None, converge_m: float = 0.25,
                  relative: np.ndarray | None = None,
                  relative_sigmas: tuple[float, float, float] = SCAN_MATCH_SIGMAS) -> DriveResult:
    """Localize a drive; with ``dropout_s``, also the dropout figures.

    ``relative``: ``(M, 5)`` rows ``(i, j, dx, dy, dyaw)`` (:class:`ScanDrive`), added
    with ``Localizer.add_relative_pose(i, j, ...)`` right after pose ``j``'s odometry
    (the Navigator's order: odometry, scan match, GPS, update).

    Recovery time: seconds after GPS returns until the online estimate comes
    within ``converge_m`` of the ``baseline`` run's online estimate (the same drive
    and the same GPS noise, without the dropout) and stays there for 10 s. Without
    a baseline: until the online error falls below ``normal_band_m`` (else
    ``max(0.5, 2 × RMS error in the 30 s before the dropout)``) and stays for 10 s.
    """
    cfg = config or LocalizerConfig()
    loc = Localizer(cfg)
    loc.initialize(drive.t_s[0], drive.truth[0], sigmas=(0.5, 0.5, 0.05))
    n = len(drive.odom)
    gps = dict(zip(drive.gps_k.tolist(), drive.gps_xy))
    rel = {} if relative is None else {int(r[1]): r for r in np.asarray(relative, dtype=float).reshape(-1, 5)}
    online = np.empty((n + 1, 3))
    online[0] = drive.truth[0]
    sig = np.zeros(n + 1)
    pvar = np.zeros(n + 1)
    ms = np.empty(n)
    dr = np.empty((n + 1, 3))
    dr[0] = drive.truth[0]
    for k in range(n):
        loc.add_odometry(drive.t_s[k + 1], drive.odom[k])
        if k + 1 in rel:
            r = rel[k + 1]
            if int(r[0]) >= loc.first_live_index:
                loc.add_relative_pose(int(r[0]), k + 1, r[2:5], relative_sigmas)
        if k + 1 in gps:
            loc.add_gps(gps[k + 1])
        est = loc.update()
        online[k + 1] = est.pose.as_array()
        sig[k + 1] = est.sigma_xy_m if cfg.compute_covariance else np.nan
        pvar[k + 1] = est.covariance[0, 0] + est.covariance[1, 1]
        ms[k] = est.update_ms
        c, s = math.cos(dr[k, 2]), math.sin(dr[k, 2])
        dx, dy, dth = drive.odom[k]
        dr[k + 1] = (dr[k, 0] + c * dx - s * dy, dr[k, 1] + s * dx + c * dy, dr[k, 2] + dth)
    _, smoothed = loc.trajectory()
    err = np.hypot(*(online[:, :2] - drive.truth[:, :2]).T)
    res = dict(ate_online_m=ate_rmse(online, drive.truth).rmse_m,
               ate_smoothed_m=ate_rmse(smoothed, drive.truth).rmse_m,
               ate_dead_reckoning_m=ate_rmse(dr, drive.truth).rmse_m, errors_m=err, online=online, update_ms=ms, sigma_xy_m=sig,
               pos_var_m2=pvar, n_resets=loc.n_resets)
    if dropout_s is not None:
        t = drive.t_s
        before = err[(t >= dropout_s[0] - 30.0) & (t < dropout_s[0])]
        during = err[(t >= dropout_s[0]) & (t < dropout_s[1])]
        e_before = float(np.sqrt(np.mean(before ** 2)))
        thresh = normal_band_m if normal_band_m is not None else max(0.5, 2.0 * e_before)
        after = np.nonzero(t >= dropout_s[1])[0]
        rec = float("nan")
        # recovered: from then on (for the next 10 s at least) the error stays under the threshold
        gap = err if baseline is None else np.hypot(*(online[:, :2] - baseline.online[:, :2]).T)
        lim = thresh if baseline is None else converge_m
        for i in after:
            win = gap[i:i + int(round(10.0 / (t[1] - t[0])))]
            if np.all(win < lim):
                rec = float(t[i] - dropout_s[1])
                break
        res.update(dropout_peak_m=float(during.max()), error_before_m=e_before, recovery_s=rec)
    return DriveResult(**res)


def reference_paths(scale: float = 1.0) -> dict[str, np.ndarray]:
    """Straight (30 m), 90° corner (15 m + 15 m) and S-curve (40 m, ±4 m) reference paths, times ``scale``."""
    return {
        "straight": scale * np.array([[0.0, 0.0], [30.0, 0.0]]),
        "corner": scale * np.array([[0.0, 0.0], [15.0, 0.0], [15.0, 15.0]]),
        "s_curve": scale * np.column_stack([np.linspace(0, 40, 400), 4.0 * np.sin(np.linspace(0, 2 * np.pi, 400))]),
    }


PATHS = reference_paths()


@dataclass(frozen=True)
class LoopResult:
    rms_cross_track_m: float
    max_cross_track_m: float
    travel_time_s: float
    reached: bool
    commands: np.ndarray   #: (K, 2)
    limits: np.ndarray     #: (K, 2) v_max, omega_max per step
    raw_v: np.ndarray      #: (K,) the solver's first planned v (unclipped)
    solve_ms: np.ndarray
    sources: list


def closed_loop(path_xy: np.ndarray, *, threat: float = 0.0, density: float = 0.0, max_steps: int = 1500,
                supervisor: SafetySupervisor | None = None, dt_s: float = 0.1, goal_tol_m: float = 0.2,
                obstacles_xy_m: np.ndarray | None = None) -> LoopResult:
    """Supervisor (MPC + DWA) against a perfect unicycle, starting on the path's first waypoint and heading."""
    sup = supervisor or SafetySupervisor(SupervisorConfig())
    sup.mpc.reset()
    path = ReferencePath(path_xy)
    x = np.array([path.xy[0, 0], path.xy[0, 1], float(path.heading(0.0))])
    u = (0.0, 0.0)
    errs, cmds, lims, raw, ms, src = [], [], [], [], [], []
    reached = False
    k = 0
    for k in range(max_steps):
        dec = sup.step(x, path, threat=threat, density=density, current_command=u, obstacles_xy_m=obstacles_xy_m)
        u = dec.command
        cmds.append(u)
        lims.append((dec.v_max_mps, dec.omega_max_radps))
        raw.append(dec.mpc.controls[0, 0] if dec.mpc is not None else np.nan)
        ms.append(dec.mpc.solve_time_ms if dec.mpc is not None else np.nan)
        src.append(dec.source)
        x = unicycle_step(x, u[0], u[1], dt_s)
        errs.append(float(path.distance(x[:2])))
        if np.hypot(*(x[:2] - path.xy[-1])) < goal_tol_m:
            reached = True
            break
    e = np.array(errs)
    return LoopResult(float(np.sqrt(np.mean(e ** 2))), float(e.max()), (k + 1) * dt_s, reached, np.array(cmds),
                      np.array(lims), np.array(raw), np.array(ms), src)


def report(seeds: int = 5) -> None:
    """Print the tracking and GPS-drive figures (``encomp tracking [--seeds N]``; ``--seeds 0``: tracking only).

    Tracking: cross-track RMS / max of the supervisor (MPC + DWA) against a perfect
    unicycle on :func:`reference_paths` at the controller's default 1.0 m/s, with
    threat level 1 (speed against ``f_v``), at the Navigator's 1.3 m/s and at 2.0 m/s."""
    import time as _time

    print("closed-loop tracking, perfect unicycle, supervisor (MPC+DWA), nominal 1.0 m/s:")
    sup = SafetySupervisor(SupervisorConfig())
    for name, p in reference_paths().items():
        free = closed_loop(p, supervisor=sup)
        hot = closed_loop(p, supervisor=sup, threat=1.0)
        print(f"  {name:9s} rms {free.rms_cross_track_m:.4f} m  max {free.max_cross_track_m:.3f} m  "
              f"time {free.travel_time_s:.1f} s | threat 1: rms {hot.rms_cross_track_m:.4f} m time "
              f"{hot.travel_time_s:.1f} s max v {hot.commands[:, 0].max():.3f} (f_v {hot.limits[0, 0]:.3f}) "
              f"sources {sorted(set(free.sources) | set(hot.sources))}")
    for v_nom, label in ((1.3, "the Navigator's nominal"), (2.0, "the robot's maximum")):
        sup2 = SafetySupervisor(SupervisorConfig(mpc=MpcConfig(v_nominal_mps=v_nom)))
        for name, p in reference_paths().items():
            r = closed_loop(p, supervisor=sup2)
            print(f"  at {v_nom:.1f} m/s ({label}): {name:9s} rms {r.rms_cross_track_m:.4f} m  "
                  f"max {r.max_cross_track_m:.3f} m  reached {r.reached}  sources {sorted(set(r.sources))}")
    if seeds <= 0:
        return
    print("GPS drive through encomp.sim (200 m, GPS 1 Hz sigma 2 m, sim odometry drift):")
    for seed in range(seeds):
        t0 = _time.perf_counter()
        d = sim_gps_drive(seed)
        r = run_gps_drive(d)
        d2 = sim_gps_drive(seed, outages_s=((80.0, 140.0),))
        band = float(np.percentile(r.errors_m, 95))
        r2 = run_gps_drive(d2, dropout_s=(80.0, 140.0), baseline=r)
        r3 = run_gps_drive(d2, dropout_s=(80.0, 140.0), normal_band_m=band)
        print(f"  seed {seed}: ATE online {r.ate_online_m:.3f} m smoothed {r.ate_smoothed_m:.3f} m "
              f"dead reckoning {r.ate_dead_reckoning_m:.2f} m | 60 s dropout: before {r2.error_before_m:.2f} m "
              f"peak {r2.dropout_peak_m:.2f} m at-return {r2.errors_m[1400]:.2f} m recovery {r2.recovery_s:.1f} s "
              f"(to within 0.25 m of the no-dropout estimate; to the 95% error band {band:.2f} m: {r3.recovery_s:.1f} s) "
              f"(sigma_xy before {r2.sigma_xy_m[799]:.2f} end of dropout {r2.sigma_xy_m[1399]:.2f} m) "
              f"update median {np.median(r.update_ms):.3f} ms [{_time.perf_counter() - t0:.0f} s]")
