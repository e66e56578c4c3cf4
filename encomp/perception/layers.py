"""Per-cell statistics and the map layers derived from them (stage layer).

A scan is reduced to additive per-cell statistics (:class:`CellStats`); a
single-scan map and a fused map are built the same way from them, so fusing
scans equals processing their union whenever the points get the same labels.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from functools import lru_cache

from encomp.errors import InputError
from encomp.grid import GridSpec
from encomp.maps import MultiMap
from encomp.perception._kernels import (base_layers, completion_free_cover, fused_ground_z, high_cover_cells,
                                        map_layers, stamp_shelter)
from encomp.perception.config import PerceptionConfig, TraversabilityConfig
from encomp.perception.ground import DH0_M

__all__ = ["CellStats", "build_layers", "fused_ground", "goal_layers", "traversability", "shelter", "disk",
           "GROUND_WEIGHT"]

#: each ground point of the cover band counts this much in the cover density's denominator,
#: ``c = |P^c| / (|P_band| − (1 − w)·|P_ground|)``: ground seen under an overhang already counts
#: as cover, so the ground that remains is mostly open ground beside an object, and a cell of 40
#: ground returns and 3 returns of a wall face crossing its corner is not cover. Measured (IoU /
#: false cover, forest; mixed IoU; urban IoU): 0 → 0.706 / 2.24 %, 0.733, 0.851; 0.3 → 0.707 /
#: 1.73 %, 0.731, 0.851; 1 (the paper's ratio) → 0.675 / 1.44 %, 0.726, 0.859
GROUND_WEIGHT = 0.3
#: ``CoverConfig.cell_base_max_m`` compares a cell's lowest cover return with the lowest fused
#: ground within this radius of it, m
_CELL_BASE_RADIUS_M = 1.5


@dataclass
class CellStats:
    """Additive per-cell statistics on one grid (mutable accumulator).

    Attributes (all shape ``grid.shape``):
        n_all: points per cell (``|P_ij|`` of the height map).
        n_band: points at most ``cover.band_m`` above ground (``|P_ij|`` of the cover map).
        n_cover: cover points among ``n_band`` (``|P^c_ij|``).
        zmax: max z, m (``-inf`` where empty).
        g_sum, g_n: sum of ground-point z (m) and their count.
        obst_max: max height above ground of body-height obstacle points, m (``-inf`` none).
        n_band_ground: ground points among ``n_band``.
        zmin_ng: lowest z of the non-ground points above the ground, m (``inf`` none).
        zmax_up: highest z of the returns above their scan's sensor height (seen from
            below: the surface above them was not seen), m (``-inf`` none).
        n_orig: returns whose scan's sensor height was known.
        g_min: lowest z of the ground points, m (``inf`` none).
        zobs_min: lowest z of the body-height obstacle points (more than ``step_max_m``
            above their scan's ground), m (``inf`` none).
        zcov_min: lowest z of the non-ground cover points of the cover band (in their
            cover-map cell), m (``inf`` none); used with ``CoverConfig.cell_base_max_m``.
        fill_w, fill_g: the cover points added by round-object completion
            (``CoverConfig.round_max_radius_m``): stamped disc weights (in ``n_band`` and
            ``n_cover``) and the ground points turned into cover points there; kept so the
            traversability can leave completed cells out (``TraversabilityConfig.completion_blocks``).
        n_outside: points that fell outside the grid and were skipped.
    """

    grid: GridSpec
    n_all: np.ndarray
    n_band: np.ndarray
    n_cover: np.ndarray
    zmax: np.ndarray
    g_sum: np.ndarray
    g_n: np.ndarray
    obst_max: np.ndarray
    n_band_ground: np.ndarray
    zmin_ng: np.ndarray
    zmax_up: np.ndarray
    n_orig: np.ndarray
    g_min: np.ndarray
    zobs_min: np.ndarray
    zcov_min: np.ndarray | None = None
    fill_w: np.ndarray | None = None
    fill_g: np.ndarray | None = None
    n_outside: int = 0

    def __post_init__(self) -> None:
        if self.zcov_min is None:
            self.zcov_min = np.full(self.grid.shape, np.inf)
        if self.fill_w is None:
            self.fill_w = np.zeros(self.grid.shape, np.int64)
        if self.fill_g is None:
            self.fill_g = np.zeros(self.grid.shape, np.int64)

    @classmethod
    def empty(cls, grid: GridSpec) -> "CellStats":
        s = grid.shape
        return cls(grid, np.zeros(s, np.int64), np.zeros(s, np.int64), np.zeros(s, np.int64),
                   np.full(s, -np.inf), np.zeros(s), np.zeros(s, np.int64), np.full(s, -np.inf),
                   np.zeros(s, np.int64), np.full(s, np.inf), np.full(s, -np.inf), np.zeros(s, np.int64),
                   np.full(s, np.inf), np.full(s, np.inf), np.full(s, np.inf), np.zeros(s, np.int64),
                   np.zeros(s, np.int64))

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in ("n_all", "n_band", "n_cover", "zmax", "g_sum", "g_n", "obst_max",
                                              "n_band_ground", "zmin_ng", "zmax_up", "n_orig", "g_min", "zobs_min",
                                              "zcov_min", "fill_w", "fill_g")}

    def merge(self, other: "CellStats") -> None:
        """Add ``other`` (same grid) into ``self`` in place."""
        if not self.grid.same_as(other.grid):
            raise InputError(f"other.grid {other.grid} differs from this grid {self.grid}")
        for k in ("n_all", "n_band", "n_cover", "g_sum", "g_n", "n_band_ground", "n_orig", "fill_w", "fill_g"):
            getattr(self, k).__iadd__(getattr(other, k))
        np.maximum(self.zmax, other.zmax, out=self.zmax)
        np.maximum(self.obst_max, other.obst_max, out=self.obst_max)
        np.minimum(self.zmin_ng, other.zmin_ng, out=self.zmin_ng)
        np.minimum(self.g_min, other.g_min, out=self.g_min)
        np.minimum(self.zobs_min, other.zobs_min, out=self.zobs_min)
        np.minimum(self.zcov_min, other.zcov_min, out=self.zcov_min)
        np.maximum(self.zmax_up, other.zmax_up, out=self.zmax_up)
        self.n_outside += other.n_outside

    def copy(self) -> "CellStats":
        return CellStats(self.grid, *[a.copy() for a in self.arrays().values()], n_outside=self.n_outside)


def disk(radius_cells: float) -> np.ndarray:
    """Boolean disk structuring element of the given radius in cells (at least 1 cell)."""
    r = int(math.floor(radius_cells + 1e-9))
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    return (xx * xx + yy * yy) <= radius_cells * radius_cells + 1e-9


@lru_cache(maxsize=16)
def _inflation(radius_m: float, d: float) -> np.ndarray:
    # A cell is blocked when a blocked cell comes within the robot radius of its
    # centre: the blocked cell reaches half a cell towards us, hence + 0.5.
    out = disk(radius_m / d + 0.5) if radius_m > 0 else np.ones((1, 1), bool)
    out.flags.writeable = False  # shared by the cache
    return out


def traversability(grid: GridSpec, ground_m: np.ndarray, obst_max_m: np.ndarray,
                   config: TraversabilityConfig = TraversabilityConfig()) -> np.ndarray:
    """1 traversable, 0 blocked, NaN unknown.

    Blocked: a body-height obstacle (``obst_max_m``, height above ground of
    non-ground points up to ``robot_height_m + clearance_m``) above ``step_max_m``
    in the cell, or a ground slope steeper than ``max_slope_deg`` measured
    across the robot's diameter (central difference over
    ``k = max(1, round(radius/δ))`` cells, one-sided where one side is
    unobserved, so ground steps show as steep slopes). Blocked cells are
    inflated by the robot radius (every cell whose centre is within
    ``robot_radius_m`` of a blocked cell's area, to the disk approximation
    ``|Δ| ≤ r/δ + ½`` in cell-centre distance). Unknown (NaN): cells with no ground point and
    no obstacle (unobserved, or seen only above the robot).
    """
    d = grid.resolution_m
    k = max(1, int(round(config.robot_radius_m / d)))
    z = np.zeros(grid.shape, np.int64)
    g = np.asarray(ground_m, dtype=np.float64)
    ok = np.isfinite(g)
    _, _, _, trav = base_layers(z + 1, z, z, np.zeros(grid.shape), np.where(ok, g, 0.0), ok.astype(np.int64),
                                np.asarray(obst_max_m, dtype=np.float64), d, k, config.step_max_m,
                                math.tan(math.radians(config.max_slope_deg)), _inflation(config.robot_radius_m, d),
                                z, 1.0, 2.0, np.zeros((0, 0)))
    return trav


def shelter(grid: GridSpec, cover: np.ndarray, observed: np.ndarray, radius_m: float,
            cover_min: float) -> np.ndarray:
    """Cover spread over ``radius_m``: ``max_k c_k · max(0, 1 − d_k/radius)`` over
    cover cells ``k`` (``c_k ≥ cover_min``) at centre distance ``d_k``.

    NaN where the cell is unobserved and no cover is within the radius
    (unknown); 0 where observed and no cover near. In [0, 1].
    """
    return stamp_shelter(np.asarray(cover, dtype=np.float64), np.asarray(observed).astype(np.int64),
                         float(cover_min), float(radius_m) / grid.resolution_m)


def goal_layers(grid: GridSpec, goal_xy_m) -> dict[str, np.ndarray]:
    """Paper's goal map: ``goal_dist`` = distance / max distance over the map (in
    [0, 1]) and ``goal_angle = atan2(y_j − y_g, x_i − x_g)`` (rad, the paper's sign)."""
    g = np.asarray(goal_xy_m, dtype=np.float64).ravel()
    if g.shape != (2,) or not np.all(np.isfinite(g)):
        raise InputError(f"goal_xy_m must be two finite numbers, got {goal_xy_m!r}")
    dist, ang = _goal_cached(grid, float(g[0]), float(g[1]))
    return {"goal_dist": dist, "goal_angle": ang}


@lru_cache(maxsize=8)
def _goal_cached(grid: GridSpec, xg: float, yg: float):
    g = (xg, yg)
    X, Y = grid.cell_centers()
    dx, dy = X - g[0], Y - g[1]
    dist = np.hypot(dx, dy)
    mx = dist.max()
    nd = dist / mx if mx > 0 else np.zeros_like(dist)
    ang = np.arctan2(dy, dx)
    nd.flags.writeable = False  # shared by the cache
    ang.flags.writeable = False
    return nd, ang


def fused_ground(stats: CellStats, config: PerceptionConfig = PerceptionConfig()) -> np.ndarray:
    """Ground height of the fused map, ``grid.shape``, m; NaN unknown.

    The mean of the ground points per cell, except that a cell whose ground points
    span more than ``config.ground.fused_spread_m`` takes their lowest, and (unless
    ``config.ground.cone_slope_deg`` is 90) a cell above the slope cone of the fused ground
    around it is unknown. See :class:`~encomp.perception.config.GroundConfig`.
    """
    gc = config.ground
    return fused_ground_z(stats.g_sum, stats.g_n, stats.g_min, float(gc.fused_spread_m),
                          bool(gc.cone_slope_deg < 90.0),
                          math.tan(math.radians(min(gc.cone_slope_deg, 89.9))) * stats.grid.resolution_m,
                          float(DH0_M))


def build_layers(stats: CellStats, config: PerceptionConfig = PerceptionConfig(),
                 goal_xy_m=None) -> MultiMap:
    """Map layers from statistics. NaN marks unobserved cells.

    Layers: ``height`` (max z), ``cover`` (``n_cover/n_band``; NaN where no
    point in the cover band), ``shelter``, ``traversable``, ``ground`` (:func:`fused_ground`),
    ``obstacle`` (m above the ground of the highest body-height obstacle point, i.e. a
    non-ground point up to ``robot_height_m + clearance_m``; 0 where the cell was
    observed without one, NaN unobserved: canopy overhead is not an obstacle, a trunk
    is), ``count`` (points per cell), ``underside`` (lowest non-ground return above the
    ground, world z, m; NaN where none: the base of a canopy or an eave, so
    ``underside − ground`` is the head room under an overhang while ``height``
    stays the paper's max z), ``top_unseen`` (1 where the cell's highest return lies
    above the sensor of its scan, i.e. was hit by a rising ray from below, so ``height``
    is only a lower bound of the cell's top — a canopy or a bush seen from a ground
    robot; 0 where the highest return was seen level or from above; NaN where no return
    came with a known sensor height), and ``goal_dist``/``goal_angle`` when a goal is given.
    """
    grid = stats.grid
    t = config.traversability
    d = grid.resolution_m
    gz = fused_ground(stats, config)
    # an obstacle measured against a scan's wrong (canopy) ground: its lowest return
    # lies above the body over the fused ground
    top = t.robot_height_m + t.clearance_m
    n_cover = stats.n_cover
    cb = config.cover.cell_base_max_m
    if math.isfinite(cb):
        # cover returns high above the fused ground near them: an overhang seen over a wrong scan ground
        high = high_cover_cells(stats.zcov_min, gz, int(math.ceil(_CELL_BASE_RADIUS_M / d - 1e-9)), float(cb))
        if high.any():
            n_cover = np.where(high, 0, n_cover)
    gw = float(GROUND_WEIGHT)
    block_cover = np.zeros((0, 0))
    if t.cover_blocks and not t.completion_blocks and stats.fill_w.any():
        # cells block by the cover of their returns only, completed disc weights left out
        block_cover = completion_free_cover(stats.n_band, stats.fill_w, n_cover, stats.fill_g, stats.n_band_ground,
                                            gw)
    # the fused obstacles, the base layers and the other per-cell layers in one pass
    height, cover, ground, trav, obstacle, count, underside, top_unseen = map_layers(
        gz, stats.zobs_min, stats.obst_max, float(top), stats.n_all, stats.n_band, n_cover, stats.zmax,
        stats.n_band_ground, gw, d, max(1, int(round(t.robot_radius_m / d))), t.step_max_m,
        math.tan(math.radians(t.max_slope_deg)), _inflation(t.robot_radius_m, d),
        float(config.shelter_cover_min) if t.cover_blocks else 2.0, block_cover, stats.zmin_ng, stats.n_orig,
        stats.zmax_up)
    shel = stamp_shelter(cover, stats.n_all, float(config.shelter_cover_min), config.shelter_radius_m / d)
    layers = {"height": height, "cover": cover, "shelter": shel, "traversable": trav, "ground": ground,
              "obstacle": obstacle, "count": count, "underside": underside, "top_unseen": top_unseen}
    if goal_xy_m is not None:
        layers.update(goal_layers(grid, goal_xy_m))
    return MultiMap(grid, layers)
