"""Exploration logs in simulation: goal-free teleoperator-like drives (top layer).

``collect(out_dir, n_worlds)`` drives a behaviour policy in procedurally generated
worlds (:func:`encomp.sim.generate`, never the evaluation scenarios) and writes
one HDF5 file per world, ``world-<k>.h5``, atomically (temporary name, then
rename); existing files are skipped, so a killed run resumes where it stopped.

Raw log format (``format = "encomp-raw-log"``, ``format_version = 1``)::

    attrs   kind, seed, world_seed, dt_s, scan_period_s, duration_s, library_version,
            bounds_m (4,), threats (JSON: waypoints, speed, eye height, range, fov, heading)
    /odom/t_s (T,)          /odom/pose (T, 3) integrated wheel odometry (x, y, yaw)
    /odom/v_omega (T, 2)    measured (v, ω)      /cmd (T, 2) commanded (v, ω)
    /gps/t_s (G,)  /gps/xy (G, 2)  /gps/sigma_m (G,)   available fixes only
    /truth/pose (T, 3)  /truth/collided (T,) /truth/exposed (T,)   for evaluation only
    /threats/xy (T, M, 2)    true threat positions at each step ("threats present")
    /scans/step (S,)  index into /odom of each scan      /scans/offsets (S + 1,)
    /scans/points (ΣN, 3) float16 returns in the level sensor frame (x forward, z up),
                          within ``max_range_m``, one return per ``decimate_m`` voxel
    /scans/mount_height_m   scalar

The behaviour policy is what a teleoperator does with no goal: pick a free
waypoint, drive to it at a speed drawn per leg (0.3–2 m/s), with steering noise,
occasional pauses and spins on the spot; look ahead on the true geometry (the
operator sees the world) and veer away from obstacles.

:func:`raw_log_sources` turns the logs into :class:`learned.dataset.LogSource` s:
poses from odometry corrected by GPS, per-step maps from the perception pipeline
(scans fused in the estimated frame) and ATAVE's threat map from the threats
present, or, while those stages are not installed, from the simple rasterizer
and line-of-sight model in :mod:`learned.rawmaps` (still built from the LiDAR
returns, never from the simulator's ground truth).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from encomp._validate import check_fields, positive
from encomp.errors import ConfigError, InputError
from encomp.geometry import Pose2, wrap_angle

__all__ = ["CollectConfig", "CollectResult", "collect", "collect_world", "raw_log_sources", "FORMAT"]

FORMAT = "encomp-raw-log"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class CollectConfig:
    duration_s: float = 240.0
    scan_period_s: float = 1.0
    size_m: float = 100.0
    kinds: tuple[str, ...] = ("urban", "forest", "mixed")
    max_range_m: float = 40.0
    decimate_m: float = 0.2
    v_range_mps: tuple[float, float] = (0.3, 2.0)

    def __post_init__(self) -> None:
        check_fields(self, duration_s=positive, scan_period_s=positive, size_m=positive, max_range_m=positive)
        object.__setattr__(self, "kinds", tuple(self.kinds))
        if not self.kinds or any(k not in ("urban", "forest", "mixed") for k in self.kinds):
            raise ConfigError(f"CollectConfig.kinds must be from urban, forest, mixed; got {self.kinds!r}")


@dataclass(frozen=True)
class CollectResult:
    written: int
    skipped: int
    files: tuple[Path, ...]


class TeleopPolicy:
    """Goal-free wandering with obstacle look-ahead (uses the true world: it is the operator)."""

    def __init__(self, world, scenario, rng: np.random.Generator, cfg: CollectConfig):
        self.world, self.sc, self.rng, self.cfg = world, scenario, rng, cfg
        self.wp = self._free_point()
        self.speed = float(rng.uniform(*cfg.v_range_mps))
        self.pause_until = -1.0
        self.spin_until = -1.0
        self.spin_dir = 1.0
        self.noise = 0.0

    def _free_point(self) -> np.ndarray:
        x0, y0, x1, y1 = self.sc.bounds_m
        for _ in range(200):
            p = self.rng.uniform([x0 + 5, y0 + 5], [x1 - 5, y1 - 5])
            if self.world.clearance(p[None])[0] > 1.5:
                return p
        return np.array([(x0 + x1) / 2, (y0 + y1) / 2])

    def __call__(self, pose: Pose2, t: float) -> tuple[float, float]:
        rng = self.rng
        if t < self.pause_until:
            return 0.0, 0.0
        if t < self.spin_until:
            return 0.0, 1.2 * self.spin_dir
        if np.hypot(*(self.wp - pose.xy)) < 2.0 or rng.random() < 0.002:
            self.wp = self._free_point()
            self.speed = float(rng.uniform(*self.cfg.v_range_mps))
            u = rng.random()
            if u < 0.08:
                self.pause_until = t + rng.uniform(1.0, 4.0)
            elif u < 0.16:
                self.spin_until = t + rng.uniform(1.0, 3.0)
                self.spin_dir = float(rng.choice([-1.0, 1.0]))
        desired = math.atan2(self.wp[1] - pose.y_m, self.wp[0] - pose.x_m)
        self.noise = 0.9 * self.noise + rng.normal(0.0, 0.08)
        # look ahead along a fan of headings (true geometry: the operator sees the robot)
        look = np.array([0.5, 1.0, 1.8, 2.6])
        def clear(dth):
            th = pose.yaw_rad + dth
            pts = pose.xy[None] + look[:, None] * np.array([math.cos(th), math.sin(th)])[None]
            return float(self.world.clearance(pts).min())
        margin = 0.33 + 0.35
        steer = float(wrap_angle(desired - pose.yaw_rad))
        if clear(0.0) > margin and clear(float(np.clip(steer, -0.5, 0.5))) > margin:
            w = 1.2 * steer + self.noise
            v = self.speed
        else:
            fan = np.linspace(-2.4, 2.4, 13)
            c = np.array([clear(d) for d in fan])
            best = float(fan[int(np.argmax(c - 0.05 * np.abs(fan)))])
            w = 2.0 * best
            v = 0.4 * self.speed if clear(best) > margin and abs(best) < 0.8 else 0.0
        w = float(np.clip(w, -1.5, 1.5))
        v = float(np.clip(v * (1.0 - 0.4 * abs(w) / 1.5), 0.0, 2.0))
        return v, w


def collect_world(path: str | os.PathLike, k: int, seed: int, cfg: CollectConfig = CollectConfig()) -> Path:
    """Drive world ``k`` and write its log atomically to ``path``."""
    import h5py

    from encomp import __version__
    from encomp.sim import Simulator, generate

    kind = cfg.kinds[k % len(cfg.kinds)]
    world_seed = 100_000 + seed * 10_007 + k  # away from the scenario files' seeds
    sc = generate(kind, world_seed, size_m=cfg.size_m)
    sim = Simulator(sc, seed=world_seed)
    rng = np.random.default_rng([seed, k, 17])
    pol = TeleopPolicy(sim.world, sc, rng, cfg)
    dt = sim.config.dt_s
    n = int(round(cfg.duration_s / dt))
    every = max(1, int(round(cfg.scan_period_s / dt)))
    T = n + 1
    t_s = np.zeros(T)
    odom = np.zeros((T, 3))
    vo = np.zeros((T, 2))
    cmd = np.zeros((T, 2))
    truth = np.zeros((T, 3))
    coll = np.zeros(T, np.uint8)
    expo = np.zeros(T, np.uint8)
    thr = np.zeros((T, len(sc.threats), 2))
    gps_t, gps_xy, gps_s = [], [], []
    scan_step, offsets, pts = [], [0], []
    step = sim.last
    for i in range(T):
        t_s[i] = step.t_s
        odom[i] = step.odom.pose.as_array()
        vo[i] = (step.odom.v_mps, step.odom.omega_radps)
        truth[i] = step.pose.as_array()
        coll[i] = step.collided
        expo[i] = step.exposed
        thr[i] = step.threats.xy_m
        if step.gps.available:
            gps_t.append(step.t_s)
            gps_xy.append(step.gps.xy_m)
            gps_s.append(step.gps.sigma_m)
        if i % every == 0:
            sc_ = sim.scan()
            p = sc_.points_sensor
            p = p[np.linalg.norm(p[:, :2], axis=1) <= cfg.max_range_m]
            if cfg.decimate_m > 0:  # one return per voxel keeps logs small (~4x)
                _, first = np.unique(np.floor(p / cfg.decimate_m).astype(np.int64), axis=0, return_index=True)
                p = p[np.sort(first)]
            pts.append(p.astype(np.float16))
            scan_step.append(i)
            offsets.append(offsets[-1] + len(p))
        if i == T - 1:
            break
        v, w = pol(step.pose, step.t_s)  # the operator sees the true robot
        cmd[i] = (v, w)
        step = sim.step(v, w)
        if step.collided:
            pol.wp = pol._free_point()
            sim.collided = False
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs.update(dict(format=FORMAT, format_version=FORMAT_VERSION, library_version=__version__,
                                kind=kind, seed=seed, world_index=k, world_seed=world_seed, dt_s=dt,
                                scan_period_s=every * dt, duration_s=cfg.duration_s, bounds_m=np.array(sc.bounds_m),
                                threats=json.dumps([dict(waypoints=[list(w) for w in th.waypoints],
                                                         speed_mps=th.speed_mps, eye_height_m=th.eye_height_m,
                                                         range_m=th.range_m, fov_deg=th.fov_deg,
                                                         heading_deg=th.heading_deg) for th in sc.threats])))
            f["odom/t_s"] = t_s
            f["odom/pose"] = odom
            f["odom/v_omega"] = vo
            f["cmd"] = cmd
            f["gps/t_s"] = np.asarray(gps_t, float)
            f["gps/xy"] = np.asarray(gps_xy, float).reshape(-1, 2)
            f["gps/sigma_m"] = np.asarray(gps_s, float)
            f["truth/pose"] = truth
            f["truth/collided"] = coll
            f["truth/exposed"] = expo
            f["threats/xy"] = thr
            f["scans/step"] = np.asarray(scan_step, np.int64)
            f["scans/offsets"] = np.asarray(offsets, np.int64)
            f.create_dataset("scans/points", data=np.concatenate(pts), compression="lzf",
                             chunks=(min(65536, max(1, offsets[-1])), 3))
            f["scans/mount_height_m"] = sim.config.lidar.mount_height_m
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _job(args):
    path, k, seed, cfg = args
    collect_world(path, k, seed, cfg)
    return k


def collect(out_dir: str | os.PathLike, n_worlds: int, seed: int = 0, cfg: CollectConfig = CollectConfig(),
            workers: int = 2, progress: bool = True) -> CollectResult:
    """Collect ``n_worlds`` logs into ``out_dir`` across ``workers`` processes (skips existing files)."""
    if isinstance(n_worlds, bool) or not isinstance(n_worlds, int) or n_worlds <= 0:
        raise InputError(f"n_worlds must be a positive int, got {n_worlds!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers <= 0:
        raise InputError(f"workers must be a positive int, got {workers!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = tuple(out / f"world-{k:05d}.h5" for k in range(n_worlds))
    todo = [(str(p), k, seed, cfg) for k, p in enumerate(files) if not p.exists()]
    from tqdm import tqdm

    bar = tqdm(total=n_worlds, initial=n_worlds - len(todo), desc="collect", unit="world", disable=not progress,
               dynamic_ncols=True)
    try:
        if workers == 1 or len(todo) <= 1:
            for a in todo:
                _job(a)
                bar.update(1)
        else:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(workers) as pool:
                for _ in pool.imap_unordered(_job, todo):
                    bar.update(1)
    finally:
        bar.close()
    return CollectResult(len(todo), n_worlds - len(todo), files)


# ------------------------------------------------------------------------ raw logs -> LogSource

def _gps_corrected(odom: np.ndarray, t_s: np.ndarray, gps_t: np.ndarray, gps_xy: np.ndarray,
                   smooth_s: float = 60.0) -> np.ndarray:
    """Odometry poses shifted by a smoothed odometry→GPS offset (a simple stand-in for the factor graph)."""
    out = odom.copy()
    if len(gps_t) < 3:
        return out
    idx = np.clip(np.searchsorted(t_s, gps_t), 0, len(t_s) - 1)
    off = gps_xy - odom[idx, :2]
    for d in range(2):
        # Gaussian-weighted average of offsets around each time
        w = np.exp(-0.5 * ((t_s[:, None] - gps_t[None, :]) / smooth_s) ** 2) + 1e-12
        out[:, d] += (w * off[None, :, d]).sum(1) / w.sum(1)
    return out


def raw_log_sources(raw_dir: str | os.PathLike, decision_dt_s: float = 1.0,
                    grid_resolution_m: float = 0.5) -> list[Callable[[], "object"]]:
    """One callable per raw log returning its :class:`learned.dataset.LogSource` (lazy)."""
    raw = Path(raw_dir)
    files = sorted(raw.glob("world-*.h5"))
    if not files:
        raise InputError(f"{raw}: no raw logs (world-*.h5) found")
    return [lambda f=f: _log_source(f, decision_dt_s, grid_resolution_m) for f in files]


def _log_source(path: Path, decision_dt_s: float, res: float):
    import h5py

    from learned.dataset import LogSource
    from learned.rawmaps import MapBuilder

    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != FORMAT:
                raise InputError(f"{path}: attribute 'format' is {f.attrs.get('format')!r}, expected {FORMAT!r}")
            t_s = np.asarray(f["odom/t_s"])
            odom = np.asarray(f["odom/pose"])
            gps_t = np.asarray(f["gps/t_s"])
            gps_xy = np.asarray(f["gps/xy"])
            steps = np.asarray(f["scans/step"])
            offs = np.asarray(f["scans/offsets"])
            pts = np.asarray(f["scans/points"], dtype=np.float32)
            mount = float(f["scans/mount_height_m"][()])
            threats = json.loads(f.attrs["threats"])
            thr_xy = np.asarray(f["threats/xy"])
            bounds = np.asarray(f.attrs["bounds_m"], float)
    except (OSError, KeyError) as exc:
        raise InputError(f"{path}: unreadable raw log ({exc})") from None
    est = _gps_corrected(odom, t_s, gps_t, gps_xy)
    est[:, 2] = odom[:, 2]
    dt = float(np.median(np.diff(t_s)))
    every = max(1, int(round(decision_dt_s / dt)))
    dec = np.arange(0, len(t_s), every)
    scans = {int(s): pts[offs[k]:offs[k + 1]] for k, s in enumerate(steps)}
    mb = MapBuilder(bounds, res, threats=threats, mount_height_m=mount)
    cache = {"t": -1, "maps": None, "fused_upto": -1}

    def maps_at(t: int):
        i = int(dec[t])
        if cache["t"] != t:
            for s in sorted(scans):
                if cache["fused_upto"] < s <= i:
                    mb.add_scan(scans[s], Pose2.from_array(est[s]))
                    cache["fused_upto"] = s
            cache["maps"] = mb.maps(threat_xy=thr_xy[i])
            cache["t"] = t
        return cache["maps"]

    return LogSource(poses=est[dec], maps_at=maps_at, name=path.name)
