"""Planning maps: fused LiDAR maps, the threat belief, ATAVE's τ/φ, and the planner's cost
(pipeline layer; robot side).

:class:`MapBuilder` is the part of the closed loop that turns observations into the
maps a decision is made on: it fuses scans into a rolling world-frame
:class:`~encomp.perception.FusedMap`, keeps the :class:`~encomp.atave.ThreatBelief`
(prior from the known threats, updated with the robot's own view and detections),
and builds the planning maps (perception layers, geofence, ``belief``, ``tau``,
``phi``, never-observed cells priced by ATAVE's prediction, the cover attraction).
The :class:`~encomp.Navigator`, :func:`encomp.plan`, data collection and the
Gymnasium environment all build their maps through it.

Grid convention: layers are ``(nx, ny)`` arrays, axis 0 along x (east), axis 1
along y (north); see :class:`~encomp.grid.GridSpec`.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from encomp import _validate as V
from encomp._edt import bounded_sq_edt, clipped_ramp
from encomp._fastnp import nan_to_num  # np.nan_to_num, one pass
from encomp._memo import LastResults
from encomp.atave import (AtaveConfig, AtaveResult, KnownThreat, ThreatBelief, ThreatBeliefConfig, ThreatObservation,
                          assess, viewshed)
from encomp.errors import ConfigError, GoalError, InputError
from encomp.geometry import Pose2
from encomp.maps import MultiMap
from encomp.perception import FusedMap, PerceptionConfig
from encomp.perception.fusion import MAX_WINDOW_CELLS
from encomp.types import LidarScan, MissionContext, Observation

__all__ = ["MapConfig", "MapBuilder", "mission_window_m", "mission_fused_map", "registered_cloud", "threat_layers",
           "with_cover_attraction", "with_predicted_unknown", "with_geofence"]

#: ATAVE's sight lines cross never-observed cells as open ground, so there its φ is what the
#: known occluders alone predict; an unseen cell still costs at least this (the premium for
#: not having seen it; see :func:`with_predicted_unknown`)
UNKNOWN_PHI_FLOOR = 0.2


def mission_window_m(start_xy, goal_xy, size_m: float | None = None) -> float:
    """Edge of the square map window of a mission, m: ``size_m``, or the start–goal distance
    plus 24 m (12 m beyond each end for detours), at least 100 m."""
    if size_m is not None:
        return float(size_m)
    d = float(np.hypot(*(np.asarray(goal_xy, dtype=np.float64) - np.asarray(start_xy, dtype=np.float64))))
    return max(100.0, d + 24.0)


def mission_fused_map(config: "MapConfig", start_xy, goal_xy) -> FusedMap:
    """The empty fused map of a mission: a :func:`mission_window_m` square at
    ``config.map_resolution_m``, centred between ``start_xy`` and ``goal_xy`` (world, m),
    re-centred once the robot is within 4 m of its edge."""
    start, goal = np.asarray(start_xy, dtype=np.float64), np.asarray(goal_xy, dtype=np.float64)
    size = mission_window_m(start, goal, config.map_size_m)
    return FusedMap(size, config.map_resolution_m, config.perception, recenter_m=0.5 * size - 4.0,
                    center_xy_m=tuple(0.5 * (start + goal)))


def registered_cloud(scan: LidarScan, pose: Pose2) -> np.ndarray:
    """``(N, 3)`` float32 world points of ``scan`` registered at ``pose``: the sensor-frame
    returns placed by the pose, raised to the sensor's altitude (``scan.origin_world[2]``:
    GPS/IMU altitude on a robot, the sensor origin in simulation)."""
    pw = pose.transform_points(scan.points_sensor)
    pw[:, 2] += float(scan.origin_world[2])
    return pw.astype(np.float32)


def threat_layers(maps: MultiMap, belief_p: np.ndarray, trajectory_xy, config: AtaveConfig) -> tuple[MultiMap, AtaveResult]:
    """ATAVE on ``maps``: returns the maps with ``belief``, ``tau``, ``phi`` added, and the result.

    φ is set to NaN on never-observed cells (NaN height): ATAVE's line of sight treats
    unknown cells as transparent, which makes every unexplored area look exposed; the
    planner prices NaN φ at its ``CostConfig.unknown_phi`` instead (a documented prior)."""
    res = assess(maps, belief_p, trajectory_xy=trajectory_xy, config=config)
    phi_m = np.where(np.isnan(np.asarray(maps["height"], dtype=np.float64)), np.nan, res.phi)
    return maps.with_layers(phi=phi_m, tau=res.tau, belief=res.belief), res


def with_cover_attraction(maps: MultiMap, weight: float, near_m: float = 2.0, far_m: float = 3.0,
                          cover_min: float = 0.5) -> MultiMap:
    """The planning cost for ``encomp``: ``φ + w·a`` (clipped to [0, 1]) where φ is known.

    ``a`` is 0 within ``near_m`` of a cover cell (``cover ≥ cover_min``), rises linearly
    to 1 at ``far_m`` and stays 1 beyond (centre distances, m): among hidden routes the
    one beside cover is cheaper (the paper's cover reward and its cover-utilization
    metric), and being closer than ``near_m`` earns nothing, so the robot does not
    scrape walls. With w = 0.1 (the default) and ``phi_weight`` 10 a metre away from cover costs 2 m
    of travel beside it. ATAVE's φ stays in ``phi_atave``. No cover cell: unchanged.
    """
    if weight <= 0 or "cover" not in maps:
        return maps
    if not 0 <= near_m < far_m:
        raise InputError(f"with_cover_attraction needs 0 <= near_m < far_m, got near_m={near_m!r}, far_m={far_m!r}")
    cover = nan_to_num(np.asarray(maps["cover"], dtype=np.float64), nan=0.0) >= cover_min
    if not cover.any():
        return maps
    a = _COVER_PENALTY(cover, float(maps.grid.resolution_m), float(near_m), float(far_m))
    phi = np.asarray(maps["phi"], dtype=np.float64)
    return maps.with_layers(phi_atave=phi, cover_attraction=1.0 - a, phi=np.clip(phi + weight * a, 0.0, 1.0))


def _cover_penalty(cover: np.ndarray, resolution_m: float, near_m: float, far_m: float) -> np.ndarray:
    reach = int(math.ceil(far_m / resolution_m)) + 1  # beyond it the penalty is 1 whatever the distance
    if reach <= 32:
        # exact squared distances up to ``reach`` cells (encomp._edt), the root taken as the EDT does
        # (one pass: clip((sqrt(d2)·res - near) / (far - near), 0, 1), inf beyond reach)
        return clipped_ramp(bounded_sq_edt(cover, reach), reach, resolution_m, near_m, far_m)
    else:
        from scipy import ndimage

        d_m = ndimage.distance_transform_edt(~cover) * resolution_m
    return np.clip((d_m - near_m) / (far_m - near_m), 0.0, 1.0)


# the cover layer changes only when a scan is fused: its EDT is memoized on its content
_COVER_PENALTY = LastResults(_cover_penalty, size=2)


def with_predicted_unknown(maps: MultiMap, phi_atave: np.ndarray, floor: float) -> MultiMap:
    """Fill never-observed cells of ``maps["phi"]`` with ``max(floor, φ_ATAVE)``.

    ATAVE's sight lines run over unknown cells as if they were open ground (they never
    occlude), so on a never-observed cell its φ is what the *known* occluders alone
    predict: a cell behind an observed wall or bush belt comes out hidden, one in the
    open comes out seen. That keeps the planner from preferring an unexplored open
    field to a known exposed strip, or a known exposed strip to the unexplored lee of
    a belt of cover (both happened with a flat ``unknown_phi``). ``floor`` (in [0, 1])
    is the premium for not having seen the cell: where the prediction says hidden, a
    metre there still costs ``1 + phi_weight·floor``. Observed cells are unchanged.

    Args:
        maps: with a ``phi`` layer, NaN on never-observed cells.
        phi_atave: ``maps.grid.shape`` ATAVE's φ on every cell (``AtaveResult.phi``).
    """
    if not 0.0 <= floor <= 1.0:
        raise InputError(f"with_predicted_unknown needs floor in [0, 1], got {floor!r}")
    phi_atave = np.asarray(phi_atave, dtype=np.float64)
    if phi_atave.shape != maps.grid.shape:
        raise InputError(f"with_predicted_unknown needs phi_atave of shape {maps.grid.shape}, got {phi_atave.shape}")
    phi = np.asarray(maps["phi"], dtype=np.float64)
    unknown = np.isnan(phi)
    if not unknown.any():
        return maps
    pred = np.maximum(floor, nan_to_num(phi_atave, nan=1.0))
    return maps.with_layers(phi=np.where(unknown, np.clip(pred, 0.0, 1.0), phi))


def with_geofence(maps: MultiMap, bounds_m) -> MultiMap:
    """Cells whose centres lie outside the operating area are not traversable.

    ``bounds_m``: ``(x_min, y_min, x_max, y_max)``, world frame, m (the mission's area,
    ``MissionContext.bounds_m``). Beyond it the LiDAR sees nothing, so those cells stay
    unknown, and where ATAVE predicts them hidden a route along the outside of the area
    is cheap (measured: forest seeds 5 and 6 drove along the world's southern edge, at
    y ≈ 0, until the time limit). The edge is not inflated: the robot's centre may come
    up to it. Other layers are unchanged.
    """
    b = np.asarray(bounds_m, dtype=np.float64).ravel()
    if b.shape != (4,) or not np.all(np.isfinite(b)) or b[2] <= b[0] or b[3] <= b[1]:
        raise InputError(f"bounds_m must be finite (x_min, y_min, x_max, y_max) with x_min < x_max and "
                         f"y_min < y_max, got {bounds_m!r}")
    X, Y = maps.grid.cell_centers()
    out = (X < b[0]) | (X > b[2]) | (Y < b[1]) | (Y > b[3])
    if not out.any():
        return maps
    trav = np.asarray(maps["traversable"], dtype=np.float64)
    return maps.with_layers(traversable=np.where(out, 0.0, trav))


@dataclass(frozen=True)
class MapConfig:
    """Settings of the planning maps.

    Attributes:
        map_size_m: edge of the fused window; None = sized to hold start and goal
            (:func:`mission_window_m`).
        map_resolution_m: fused map cell size, m.
        perceive_every: fuse every N-th control period's scan (default 2: 5 Hz maps from a
            10 Hz LiDAR, the compute a 2-core machine affords; 1 = every scan).
        perception: LiDAR → map layers.
        belief: the threat belief's motion and observation model.
        atave: τ/ρ/φ (:class:`~encomp.atave.AtaveConfig`; its ``vantage_radius_m`` ≈ 1.3 ×
            ``threat_prior_sigma_m`` gathers a known threat's prior mass into its vantage point).
        threat_prior_sigma_m: position uncertainty of the known threats' prior, m.
        seen_range_m: how far the robot's own view clears the belief (cells in sight and
            within range hold no threat unless detected), m.
        geofence: cells outside the mission's area (``MissionContext.bounds_m``) are not
            traversable (:func:`with_geofence`).
        max_goal_distance_m: a mission whose goal lies farther than this from the start (m) is
            a :class:`~encomp.errors.GoalError` at :meth:`MapBuilder.reset`: the fused window is
            sized from that distance. A ground LiDAR sees ~100 m.
    """

    map_size_m: float | None = None
    map_resolution_m: float = 0.5
    perceive_every: int = 2
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    belief: ThreatBeliefConfig = field(default_factory=ThreatBeliefConfig)
    atave: AtaveConfig = field(default_factory=AtaveConfig)
    threat_prior_sigma_m: float = 1.5
    seen_range_m: float = 40.0
    geofence: bool = True
    max_goal_distance_m: float = 500.0

    def __post_init__(self) -> None:
        V.check_fields(self, map_resolution_m=V.positive, perceive_every=V.positive_int,
                       threat_prior_sigma_m=V.positive, seen_range_m=V.positive, max_goal_distance_m=V.positive)
        if self.map_size_m is not None:
            V.positive("MapConfig", "map_size_m", self.map_size_m)


class MapBuilder:
    """Observations → planning maps, with state across cycles (fused map, belief).

    Call :meth:`reset` at the mission start; then each cycle :meth:`observe` (fuses the
    scan when one is due) and, when a decision is due, :meth:`planning_maps`.

    Attributes (after :meth:`reset`):
        fused: the rolling :class:`~encomp.perception.FusedMap`.
        belief: the :class:`~encomp.atave.ThreatBelief` on the fused map's grid.
        atave: the ATAVE settings of this mission (the known threats' range and eye height).
        last_scan_t: time of the last fused scan, s (``-inf`` before the first).
    """

    def __init__(self, config: MapConfig | None = None):
        self.config = config or MapConfig()

    def reset(self, context: MissionContext, known: list | None = None, maps: MultiMap | None = None) -> None:
        """Start a mission: an empty window between start and goal, the known threats' prior.

        Args:
            context: the mission.
            known: the known threats' priors (:class:`~encomp.atave.KnownThreat`, each with its
                own σ); default: ``context.known_threats_xy`` with ``threat_prior_sigma_m``.
            maps: perception maps to plan on instead of fused scans (their grid is the
                window; :meth:`add_scan` and :meth:`clear` are then unavailable).

        Raises:
            GoalError: ``context.goal_xy`` farther than ``max_goal_distance_m`` from the start.
            ConfigError: a window of more than ``MAX_WINDOW_CELLS`` cells per side.
            InputError: ``maps`` that is not a MultiMap with ``height`` and ``traversable``.
        """
        cfg = self.config
        self.goal = np.asarray(context.goal_xy, dtype=np.float64)
        d = float(np.hypot(*(self.goal - context.start.xy)))
        if d > cfg.max_goal_distance_m:
            raise GoalError(f"context.goal_xy=({self.goal[0]:.6g}, {self.goal[1]:.6g}) is {d:.6g} m from the start, "
                            f"beyond MapConfig.max_goal_distance_m={cfg.max_goal_distance_m:g} m "
                            f"(the map window is sized from it)")
        if maps is not None:
            if not isinstance(maps, MultiMap) or "height" not in maps or "traversable" not in maps:
                raise InputError(f"maps must be a MultiMap with 'height' and 'traversable' layers, got "
                                 f"{list(maps) if isinstance(maps, MultiMap) else type(maps).__name__}")
            self.fused = None
            self._fixed = maps
            grid = maps.grid
        else:
            size = mission_window_m(context.start.xy, self.goal, cfg.map_size_m)
            cells = size / cfg.map_resolution_m
            if cells > MAX_WINDOW_CELLS:
                raise ConfigError(f"MapConfig.map_size_m={cfg.map_size_m!r} (window {size:.6g} m) at "
                                  f"map_resolution_m={cfg.map_resolution_m!r} would be {cells:.4g} cells per side, "
                                  f"more than {MAX_WINDOW_CELLS}")
            self.fused = mission_fused_map(cfg, context.start.xy, self.goal)
            self._fixed = None
            grid = self.fused.grid
        self.known = list(known) if known is not None else [
            KnownThreat(tuple(xy), sigma_m=cfg.threat_prior_sigma_m) for xy in context.known_threats_xy]
        self.belief = ThreatBelief.from_prior(grid, self.known, cfg.belief)
        if len(context.known_threats_range_m):  # the threats' sensing range and eye height, when told
            self.atave = replace(cfg.atave, max_range_m=float(np.max(context.known_threats_range_m)),
                                 eye_height_m=float(np.mean(context.known_threats_eye_m)))
        else:
            self.atave = cfg.atave
        self.bounds_m = context.bounds_m if cfg.geofence else None
        self._dt_s = float(context.dt_s)
        self.last_scan_t = -math.inf
        self._last_belief_t = 0.0
        self._cache = None  # ((fused map, n_scans), its MultiMap): see maps()

    def scan_due(self, t_s: float) -> bool:
        """True when a scan taken at ``t_s`` is to be fused (``perceive_every`` control periods
        after the last fused one; by time, not cycle parity, so skipped cycles keep the phase)."""
        return t_s - self.last_scan_t >= self.config.perceive_every * self._dt_s - 1e-6

    def observe(self, obs: Observation, pose: Pose2) -> bool:
        """Fuse ``obs.scan`` at ``pose`` when it is due; returns True when a scan was fused."""
        if obs.scan is None or not self.scan_due(obs.t_s):
            return False
        self.add_scan(obs.scan, pose)
        self.last_scan_t = obs.t_s
        return True

    def add_scan(self, scan: LidarScan, pose: Pose2) -> None:
        """Fuse one scan registered at ``pose`` (whatever is due)."""
        self.add_cloud(registered_cloud(scan, pose), pose)

    def add_cloud(self, cloud_world, pose: Pose2) -> None:
        """Fuse ``(N, 3)`` world-frame points taken from ``pose``.

        Raises:
            InputError: the builder plans on fixed maps (``reset(maps=...)``), or a bad cloud.
        """
        if self.fused is None:
            raise InputError("this MapBuilder plans on the maps given to reset(): it fuses no scans")
        self.fused.update(cloud_world, pose)

    def set_belief(self, belief) -> None:
        """Replace the threat belief: a :class:`~encomp.atave.ThreatBelief` or ``(nx, ny)``
        probabilities on the current maps' grid.

        Raises:
            InputError: a belief on another grid or of another shape.
        """
        grid = self.maps().grid
        if isinstance(belief, ThreatBelief):
            if not belief.grid.same_as(grid):
                raise InputError(f"belief grid {belief.grid} does not match the maps' grid {grid}")
            self.belief = belief
            return
        p = V.as_float_array("belief", belief)
        if p.shape != grid.shape:
            raise InputError(f"belief has shape {p.shape}, the maps' grid needs {grid.shape}")
        self.belief = ThreatBelief.from_probabilities(grid, p, self.config.belief)

    def maps(self) -> MultiMap:
        """The fused perception layers (and goal layers, geofence), rebuilt only when a scan
        was fused since the last call (the layers are a pure function of the fused statistics);
        with fixed maps, those (with goal layers and geofence)."""
        if self._fixed is not None:
            return self._fixed_maps()
        key = (self.fused, self.fused.n_scans)
        cached = self._cache
        if cached is not None and cached[0][0] is key[0] and cached[0][1] == key[1]:
            return cached[1]
        maps = self.fused.to_multimap(tuple(self.goal))
        if self.bounds_m is not None:
            maps = with_geofence(maps, self.bounds_m)
        self._cache = (key, maps)
        return maps

    def update_belief(self, t_s: float, pose: Pose2, detections_xy, maps: MultiMap | None = None) -> None:
        """Predict the belief to ``t_s`` and update it with the robot's view from ``pose``
        (negative information within ``seen_range_m``) and its detections ``(K, 2)`` (world, m)."""
        maps = maps if maps is not None else self.maps()
        g = maps.grid
        if not self.belief.grid.same_as(g):  # the fused window moved: rebuild the prior there
            self.belief = ThreatBelief.from_prior(g, self.known, self.config.belief)
        dt = t_s - self._last_belief_t
        if dt > 0:
            self.belief = self.belief.predicted(dt)
        self._last_belief_t = t_s
        h = maps["height"]
        if g.contains(pose.xy):
            seen = viewshed(np.where(np.isfinite(h), h, np.nan), g, pose.xy, self.atave.target_height_m + 0.1,
                            self.atave.eye_height_m, self.config.seen_range_m)
            seen = np.asarray(seen, dtype=np.float64)
        else:
            seen = np.zeros(g.shape)
        det = np.asarray(detections_xy, dtype=np.float64).reshape(-1, 2)
        det = det[g.contains(det)] if len(det) else det
        self.belief = self.belief.updated(ThreatObservation(np.clip(seen, 0, 1), det))

    def planning_maps(self, t_s: float, pose: Pose2, detections_xy=(), trajectory_xy=None,
                      cover_weight: float = 0.0, timings: dict | None = None,
                      update_belief: bool = True) -> tuple[MultiMap, AtaveResult]:
        """The maps a decision at ``t_s`` from ``pose`` is made on, and ATAVE's result.

        The belief is updated first (:meth:`update_belief`; skipped with ``update_belief``
        False, for a belief given as final); then τ and φ along
        ``trajectory_xy`` (the path being tracked, or None); never-observed cells are priced
        by ATAVE's prediction (:func:`with_predicted_unknown`); with ``cover_weight`` > 0 φ
        gains the cover attraction (:func:`with_cover_attraction`; ``encomp`` plans on it).
        ``timings`` (optional) receives ``maps_ms`` and ``atave_ms``."""

        t0 = time.perf_counter()
        maps = self.maps()
        t1 = time.perf_counter()
        if update_belief:
            self.update_belief(t_s, pose, detections_xy, maps)
        maps, res = threat_layers(maps, self.belief.p, trajectory_xy, self.atave)
        if cover_weight > 0:
            maps = with_cover_attraction(maps, cover_weight)
        maps = with_predicted_unknown(maps, res.phi, UNKNOWN_PHI_FLOOR)
        if timings is not None:
            timings["maps_ms"] = (t1 - t0) * 1e3
            timings["atave_ms"] = (time.perf_counter() - t1) * 1e3
        return maps, res

    def _fixed_maps(self) -> MultiMap:
        if self._cache is None:
            maps = self._fixed
            if "goal_dist" not in maps:
                from encomp.perception import goal_layers

                maps = maps.with_layers(**goal_layers(maps.grid, tuple(self.goal)))
            if self.bounds_m is not None:
                maps = with_geofence(maps, self.bounds_m)
            self._cache = (None, maps)
        return self._cache[1]

    def clear(self) -> None:
        """Forget the fused map (same window); new scans rebuild it. The belief is kept.
        Nothing to forget with fixed maps."""
        if self.fused is None:
            return
        f = self.fused
        g = f.grid
        self.fused = FusedMap(f.n * f.resolution_m, f.resolution_m, f.config, recenter_m=f.recenter_m,
                              center_xy_m=(g.x_min_m + 0.5 * f.n * g.resolution_m,
                                           g.y_min_m + 0.5 * f.n * g.resolution_m),
                              ground_prior=f.ground_prior)
