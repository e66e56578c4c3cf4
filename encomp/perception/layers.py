"""Per-cell statistics and the map layers derived from them (stage layer).

A scan is reduced to additive per-cell statistics (:class:`CellStats`); a
single-scan map and a fused map are built the same way from them, so fusing
scans equals processing their union whenever the points get the same labels.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from encomp.errors import InputError
from encomp.grid import GridSpec
from encomp.maps import MultiMap
from encomp.perception.config import PerceptionConfig, TraversabilityConfig

__all__ = ["CellStats", "build_layers", "goal_layers", "traversability", "shelter", "disk"]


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
    """

    grid: GridSpec
    n_all: np.ndarray
    n_band: np.ndarray
    n_cover: np.ndarray
    zmax: np.ndarray
    g_sum: np.ndarray
    g_n: np.ndarray
    obst_max: np.ndarray

    @classmethod
    def empty(cls, grid: GridSpec) -> "CellStats":
        s = grid.shape
        return cls(grid, np.zeros(s, np.int64), np.zeros(s, np.int64), np.zeros(s, np.int64),
                   np.full(s, -np.inf), np.zeros(s), np.zeros(s, np.int64), np.full(s, -np.inf))

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in ("n_all", "n_band", "n_cover", "zmax", "g_sum", "g_n", "obst_max")}

    def merge(self, other: "CellStats") -> None:
        """Add ``other`` (same grid) into ``self`` in place."""
        if not self.grid.same_as(other.grid):
            raise InputError(f"other.grid {other.grid} differs from this grid {self.grid}")
        for k in ("n_all", "n_band", "n_cover", "g_sum", "g_n"):
            getattr(self, k).__iadd__(getattr(other, k))
        np.maximum(self.zmax, other.zmax, out=self.zmax)
        np.maximum(self.obst_max, other.obst_max, out=self.obst_max)

    def copy(self) -> "CellStats":
        return CellStats(self.grid, *[a.copy() for a in self.arrays().values()])


def disk(radius_cells: float) -> np.ndarray:
    """Boolean disk structuring element of the given radius in cells (at least 1 cell)."""
    r = int(math.floor(radius_cells + 1e-9))
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    return (xx * xx + yy * yy) <= radius_cells * radius_cells + 1e-9


def traversability(grid: GridSpec, ground_m: np.ndarray, obst_max_m: np.ndarray, observed: np.ndarray,
                   config: TraversabilityConfig = TraversabilityConfig()) -> np.ndarray:
    """1 traversable, 0 blocked, NaN unknown.

    Blocked: a body-height obstacle above ``step_max_m`` in the cell, or a ground
    slope steeper than ``max_slope_deg`` measured across the robot's diameter
    (central difference over ``k = max(1, round(radius/δ))`` cells, so ground
    steps show as steep slopes); blocked cells are inflated by the robot radius.
    Unknown: cells without points, and cells whose only points are above the
    robot (no ground seen, nothing to hit).
    """
    d = grid.resolution_m
    blocked = obst_max_m > config.step_max_m
    k = max(1, int(round(config.robot_radius_m / d)))
    g = ground_m
    slope = np.full(g.shape, np.nan)
    gp = np.pad(g, k, mode="constant", constant_values=np.nan)
    sx = (gp[2 * k:, k:-k] - gp[:-2 * k, k:-k]) / (2 * k * d)
    sy = (gp[k:-k, 2 * k:] - gp[k:-k, :-2 * k]) / (2 * k * d)
    # One-sided neighbours are enough where the other side is unobserved.
    sx = np.where(np.isnan(sx), np.fmax(np.abs(gp[2 * k:, k:-k] - g), np.abs(g - gp[:-2 * k, k:-k])) / (k * d), np.abs(sx))
    sy = np.where(np.isnan(sy), np.fmax(np.abs(gp[k:-k, 2 * k:] - g), np.abs(g - gp[k:-k, :-2 * k])) / (k * d), np.abs(sy))
    slope = np.hypot(np.nan_to_num(sx), np.nan_to_num(sy))
    known_ground = np.isfinite(g)
    steep = known_ground & (slope > math.tan(math.radians(config.max_slope_deg)))
    blocked |= steep
    if config.robot_radius_m > 0 and blocked.any():
        blocked = ndimage.binary_dilation(blocked, structure=disk(config.robot_radius_m / d))
    out = np.where(blocked, 0.0, np.where(known_ground, 1.0, np.nan))
    return out


def shelter(grid: GridSpec, cover: np.ndarray, observed: np.ndarray, radius_m: float,
            cover_min: float) -> np.ndarray:
    """Cover spread over ``radius_m``: ``c_nearest · max(0, 1 − d/radius)``.

    ``d`` is the distance from the cell centre to the nearest cover cell
    (``cover ≥ cover_min``), ``c_nearest`` that cell's density. NaN where the
    cell is unobserved and no cover is within the radius (unknown); 0 where
    observed and no cover near.
    """
    cov_cells = np.nan_to_num(cover, nan=0.0) >= cover_min
    if not cov_cells.any():
        return np.where(observed, 0.0, np.nan)
    dist, idx = ndimage.distance_transform_edt(~cov_cells, return_indices=True)
    c_near = np.nan_to_num(cover, nan=0.0)[tuple(idx)]
    s = c_near * np.clip(1.0 - dist * grid.resolution_m / radius_m, 0.0, 1.0)
    return np.where(observed | (s > 0), s, np.nan)


def goal_layers(grid: GridSpec, goal_xy_m) -> dict[str, np.ndarray]:
    """Paper's goal map: ``goal_dist`` = distance / max distance over the map (in
    [0, 1]) and ``goal_angle = atan2(y_j − y_g, x_i − x_g)`` (rad, the paper's sign)."""
    g = np.asarray(goal_xy_m, dtype=np.float64).ravel()
    if g.shape != (2,) or not np.all(np.isfinite(g)):
        raise InputError(f"goal_xy_m must be two finite numbers, got {goal_xy_m!r}")
    X, Y = grid.cell_centers()
    dx, dy = X - g[0], Y - g[1]
    dist = np.hypot(dx, dy)
    mx = dist.max()
    return {"goal_dist": dist / mx if mx > 0 else np.zeros_like(dist), "goal_angle": np.arctan2(dy, dx)}


def build_layers(stats: CellStats, config: PerceptionConfig = PerceptionConfig(),
                 goal_xy_m=None) -> MultiMap:
    """Map layers from statistics. NaN marks unobserved cells.

    Layers: ``height`` (max z), ``cover`` (``n_cover/n_band``; NaN where no
    point in the cover band), ``shelter``, ``traversable``, ``ground`` (mean ground z),
    ``count`` (points per cell), and ``goal_dist``/``goal_angle`` when a goal is given.
    """
    grid = stats.grid
    observed = stats.n_all > 0
    height = np.where(observed, stats.zmax, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        cover = np.where(stats.n_band > 0, stats.n_cover / np.maximum(stats.n_band, 1), np.nan)
        ground = np.where(stats.g_n > 0, stats.g_sum / np.maximum(stats.g_n, 1), np.nan)
    trav = traversability(grid, ground, stats.obst_max, observed, config.traversability)
    shel = shelter(grid, cover, observed, config.shelter_radius_m, config.shelter_cover_min)
    layers = {"height": height, "cover": cover, "shelter": shel, "traversable": trav, "ground": ground,
              "count": stats.n_all.astype(np.float64)}
    if goal_xy_m is not None:
        layers.update(goal_layers(grid, goal_xy_m))
    return MultiMap(grid, layers)
