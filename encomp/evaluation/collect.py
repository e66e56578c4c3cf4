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
    /detections/offsets (T + 1,)  /detections/xy (ΣK, 2)   the robot's own threat detections
                          per step (the simulator's detection sensor: noisy, may hold false alarms)
    /scans/step (S,)  index into /odom of each scan      /scans/offsets (S + 1,)
    /scans/points (ΣN, 3) float16 returns in the level sensor frame (x forward, z up),
                          within ``max_range_m``, one return per ``decimate_m`` voxel
    /scans/origin_world (S, 3)  sensor position of each scan (its z is the altitude the
                          Navigator uses to lift sensor-frame returns into the world frame)
    /scans/mount_height_m   scalar

The behaviour policy is what a teleoperator does with no goal: pick a free
waypoint, drive to it at a speed drawn per leg (0.3–2 m/s), with steering noise,
occasional pauses and spins on the spot; look ahead on the true geometry (the
operator sees the world) and veer away from obstacles.

:func:`raw_log_sources` turns the logs into :class:`learned.dataset.LogSource` s:
poses, per-step maps and ATAVE's threat map exactly as the closed loop makes them
(:class:`LogReplay` runs the Navigator's localization, perception fusion and belief
update on the logged sensors), never from the simulator's ground truth.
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
FORMAT_VERSION = 2  # v2: scans/origin_world and the robot's detections (needed by the perception build)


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

    from encomp._version import __version__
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
    scan_step, offsets, pts, origins = [], [0], [], []
    det_off, det_xy = [0], []
    step = sim.last
    for i in range(T):
        t_s[i] = step.t_s
        odom[i] = step.odom.pose.as_array()
        vo[i] = (step.odom.v_mps, step.odom.omega_radps)
        truth[i] = step.pose.as_array()
        coll[i] = step.collided
        expo[i] = step.exposed
        thr[i] = step.threats.xy_m
        d = np.asarray(step.detections_xy, dtype=np.float64).reshape(-1, 2)
        det_xy.append(d)
        det_off.append(det_off[-1] + len(d))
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
            origins.append(np.asarray(sc_.origin_world, dtype=np.float64))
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
            f["detections/offsets"] = np.asarray(det_off, np.int64)
            f["detections/xy"] = np.concatenate(det_xy).reshape(-1, 2) if det_xy else np.zeros((0, 2))
            f["scans/origin_world"] = np.asarray(origins, np.float64).reshape(-1, 3)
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
            from encomp._workers import spawn_pool

            with spawn_pool(workers) as pool:  # its workers end with this process, even on SIGKILL
                for _ in pool.imap_unordered(_job, todo):
                    bar.update(1)
    finally:
        bar.close()
    return CollectResult(len(todo), n_worlds - len(todo), files)


# ------------------------------------------------------------------------ raw logs -> LogSource

def raw_log_sources(raw_dir: str | os.PathLike, decision_dt_s: float = 1.0,
                    nav_config=None) -> list[Callable[[], "object"]]:
    """One callable per raw log returning its :class:`learned.dataset.LogSource` (lazy).

    The maps are the Navigator's own (:class:`LogReplay`): ``nav_config`` is the
    :class:`~encomp.navigator.NavigatorConfig` whose perception, ATAVE, belief and
    localization settings build them (default: the Navigator's defaults)."""
    raw = Path(raw_dir)
    files = sorted(raw.glob("world-*.h5"))
    if not files:
        raise InputError(f"{raw}: no raw logs (world-*.h5) found")
    return [lambda f=f: _log_source(f, decision_dt_s, nav_config) for f in files]


@dataclass
class RawLog:
    """The sensor part of a raw log (what the robot measured), read from ``world-*.h5``."""

    path: Path
    t_s: np.ndarray
    odom: np.ndarray
    v_omega: np.ndarray
    gps_t: np.ndarray
    gps_xy: np.ndarray
    gps_sigma: np.ndarray
    scan_step: np.ndarray
    scan_offsets: np.ndarray
    scan_points: np.ndarray
    scan_origin: np.ndarray
    det_offsets: np.ndarray
    det_xy: np.ndarray
    threats: list
    start: Pose2
    bounds_m: tuple

    @classmethod
    def read(cls, path: str | os.PathLike) -> "RawLog":
        import h5py

        path = Path(path)
        try:
            with h5py.File(path, "r") as f:
                if f.attrs.get("format") != FORMAT:
                    raise InputError(f"{path}: attribute 'format' is {f.attrs.get('format')!r}, expected {FORMAT!r}")
                ver = int(f.attrs.get("format_version", 1))
                if ver < 2:
                    raise InputError(f"{path}: raw log format_version {ver} lacks 'scans/origin_world' and "
                                     f"'detections/*' (needed to rebuild the Navigator's maps); recollect it")
                truth0 = np.asarray(f["truth/pose"][0])
                out = cls(path=path, t_s=np.asarray(f["odom/t_s"]), odom=np.asarray(f["odom/pose"]),
                          v_omega=np.asarray(f["odom/v_omega"]), gps_t=np.asarray(f["gps/t_s"]),
                          gps_xy=np.asarray(f["gps/xy"]), gps_sigma=np.asarray(f["gps/sigma_m"]),
                          scan_step=np.asarray(f["scans/step"]), scan_offsets=np.asarray(f["scans/offsets"]),
                          scan_points=np.asarray(f["scans/points"], dtype=np.float32),
                          scan_origin=np.asarray(f["scans/origin_world"]),
                          det_offsets=np.asarray(f["detections/offsets"]), det_xy=np.asarray(f["detections/xy"]),
                          threats=json.loads(f.attrs["threats"]), start=Pose2.from_array(truth0),
                          bounds_m=tuple(float(b) for b in f.attrs["bounds_m"]))
        except (OSError, KeyError) as exc:
            raise InputError(f"{path}: unreadable raw log ({exc})") from None
        if not (len(out.t_s) == len(out.odom) == len(out.det_offsets) - 1):
            raise InputError(f"{path}: odom/t_s, odom/pose and detections/offsets disagree in length")
        return out


class LogReplay:
    """The Navigator's own parts replayed on a raw log: the maps the closed loop builds.

    A :class:`~encomp.localization.PoseTracker` and a :class:`~encomp.navigation.MapBuilder`
    with the settings of a :class:`~encomp.navigator.NavigatorConfig` (the parts the
    Navigator composes) are fed the logged odometry, GPS, scans (sensor frame, lifted
    with the logged sensor altitude) and the robot's own detections, cycle by cycle at
    the log's rate; scans are fused when the Navigator would fuse them
    (:meth:`MapBuilder.scan_due <encomp.navigation.MapBuilder.scan_due>`). At a decision
    step the maps are :meth:`MapBuilder.planning_maps <encomp.navigation.MapBuilder.planning_maps>`
    at the navigation pose, as the Navigator plans on them (the cover attraction of its
    planner included; no tracked path: ρ = τ). The known threats (the prior) are the
    logged threats' first positions, as ``MissionContext.from_scenario`` gives them. The
    fused window is sized to hold the whole world (the Navigator sizes it to hold start
    and goal); the mission's goal is a placeholder that centres it (the dataset's goals
    are relabelled later and enter only through the goal vector).
    """

    def __init__(self, log: RawLog, nav_config=None, with_maps: bool = True):
        from encomp.localization import PoseTracker
        from encomp.navigation import MapBuilder
        from encomp.navigator import NavigatorConfig
        from encomp.types import MissionContext

        cfg = nav_config or NavigatorConfig()
        x0, y0, x1, y1 = log.bounds_m
        cfg = cfg.with_overrides(map_size_m=max(x1 - x0, y1 - y0) + 24.0)
        self.config = cfg
        self.log, self.with_maps = log, with_maps
        centre = np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1)])
        goal = 2.0 * centre - log.start.xy  # midpoint of start and goal = world centre
        th = log.threats
        dt = float(np.median(np.diff(log.t_s))) if len(log.t_s) > 1 else 0.1
        self.context = MissionContext(tuple(goal), log.start, log.bounds_m,
                                      np.array([t["waypoints"][0] for t in th], float).reshape(-1, 2),
                                      np.array([t["range_m"] for t in th], float),
                                      np.array([t["eye_height_m"] for t in th], float),
                                      float(log.t_s[-1]) + 1.0, dt, 1.0, 0)
        self.pose_tracker = PoseTracker(cfg.pose)
        self.pose_tracker.reset(log.start, dt)
        self.map_builder = MapBuilder(cfg.maps)
        self.map_builder.reset(self.context)
        self.cover_weight = cfg.cover_weight if cfg.planner == "encomp" else 0.0
        self._scan_at = {int(s): k for k, s in enumerate(log.scan_step)}
        self.i = -1  # last cycle replayed
        self.est = np.zeros((len(log.t_s), 3))

    def observation(self, i: int):
        """The robot's :class:`~encomp.types.Observation` at cycle ``i`` of the log."""
        from encomp.types import GpsFix, LidarScan, Observation, OdomReading

        L = self.log
        pose = Pose2.from_array(L.odom[i])
        delta = Pose2.from_array(L.odom[i - 1]).between(pose) if i > 0 else Pose2(0.0, 0.0, 0.0)
        odom = OdomReading(float(L.v_omega[i, 0]), float(L.v_omega[i, 1]), pose, delta)
        g = np.nonzero(np.abs(L.gps_t - L.t_s[i]) < 1e-6)[0]
        gps = (GpsFix(True, L.gps_xy[g[0]], float(L.gps_sigma[g[0]])) if len(g)
               else GpsFix(False, np.full(2, np.nan), float("nan")))
        scan = None
        k = self._scan_at.get(i)
        if k is not None and self.with_maps:
            pts = L.scan_points[L.scan_offsets[k]:L.scan_offsets[k + 1]]
            scan = LidarScan(pts, pts, L.scan_origin[k], pose, np.zeros(len(pts), np.int16), float(L.t_s[i]))
        det = L.det_xy[L.det_offsets[i]:L.det_offsets[i + 1]]
        return Observation(float(L.t_s[i]), odom, gps, scan, det)

    def advance(self, i: int):
        """Replay cycles up to ``i`` (inclusive); returns the last Observation."""
        obs = None
        while self.i < i:
            self.i += 1
            obs = self.observation(self.i)
            pose = self.pose_tracker.update(obs)
            self.est[self.i] = pose.as_array()
            self.map_builder.observe(obs, pose)
        return obs

    def maps_at(self, i: int):
        """The Navigator's planning maps at cycle ``i`` (perception layers + belief, τ, φ), plus
        ``traversable_scan``: the traversability of cycle ``i``'s scan alone (same perception, same
        grid) for the collision reward. Fused over scans taken at pose estimates ~1 m apart, the
        Navigator's own ``traversable`` marked 42 % of the swept arcs of a log blocked where the
        robot drove without a collision; one scan registered at one pose is self-consistent (0 %)."""
        from encomp.navigation import registered_cloud
        from encomp.perception import FusedMap

        obs = self.advance(i) if i > self.i else self.observation(i)
        pose = self.pose_tracker.pose
        mb = self.map_builder
        maps, _ = mb.planning_maps(obs.t_s, pose, obs.detections_xy, None, self.cover_weight)
        if obs.scan is not None:
            fused, g = mb.fused, mb.fused.grid
            half = 0.5 * fused.n * fused.resolution_m
            one = FusedMap(2 * half, fused.resolution_m, fused.config, recenter_m=fused.recenter_m,
                           center_xy_m=(g.x_min_m + half, g.y_min_m + half))
            one.update(registered_cloud(obs.scan, pose), pose)
            if one.grid.same_as(g):
                maps = maps.with_layers(traversable_scan=one.to_multimap()["traversable"])
        return maps


def _log_source(path: Path, decision_dt_s: float, nav_config=None):
    from learned.dataset import LogSource

    log = RawLog.read(path)
    dt = float(np.median(np.diff(log.t_s)))
    every = max(1, int(round(decision_dt_s / dt)))
    dec = np.arange(0, len(log.t_s), every)
    # pass 1: the Navigator's pose estimates (localization only) for goal relabelling
    loc = LogReplay(log, nav_config, with_maps=False)
    loc.advance(len(log.t_s) - 1)
    est = loc.est
    replay = LogReplay(log, nav_config)
    state = {"t": -1, "maps": None}

    def maps_at(t: int):
        if state["t"] != t:
            state["maps"] = replay.maps_at(int(dec[t]))
            state["t"] = t
        return state["maps"]

    # actions from odometry (the relative motion over a decision period), maps in the estimated frame
    return LogSource(poses=est[dec], maps_at=maps_at, name=path.name, action_poses=log.odom[dec])
