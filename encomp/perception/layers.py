"""Per-cell statistics and the map layers derived from them (stage layer).

A scan is reduced to additive per-cell statistics (:class:`CellStats`); a
single-scan map and a fused map are built the same way from them, so fusing
scans equals processing their union whenever the points get the same labels.

The numba kernels follow the functions they serve: the accumulation of one scan into the
statistics, and the layers' passes over the cells.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numba as nb
import numpy as np

from encomp._validate import as_float_array
from encomp.errors import InputError
from encomp.grid import GridSpec
from encomp.maps import MultiMap
from encomp.perception.config import PerceptionConfig, TraversabilityConfig
from encomp.perception.ground import DH0_M, Cone, cone_envelope
from encomp.perception.numeric import divide, exact_recip

__all__ = ["CellStats", "CellArrays", "build_layers", "fused_ground", "goal_layers", "traversability", "shelter",
           "disk", "GROUND_WEIGHT"]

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


class CellArrays(NamedTuple):
    """The arrays of a :class:`CellStats` as the kernels take them (the same arrays, not copies;
    see :class:`CellStats` for each)."""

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
    zcov_min: np.ndarray
    fill_w: np.ndarray
    fill_g: np.ndarray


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
        """Statistics of no point on ``grid``."""
        s = grid.shape
        return cls(grid, np.zeros(s, np.int64), np.zeros(s, np.int64), np.zeros(s, np.int64),
                   np.full(s, -np.inf), np.zeros(s), np.zeros(s, np.int64), np.full(s, -np.inf),
                   np.zeros(s, np.int64), np.full(s, np.inf), np.full(s, -np.inf), np.zeros(s, np.int64),
                   np.full(s, np.inf), np.full(s, np.inf), np.full(s, np.inf), np.zeros(s, np.int64),
                   np.zeros(s, np.int64))

    def arrays(self) -> dict[str, np.ndarray]:
        """The statistics by name (the arrays themselves)."""
        return {k: getattr(self, k) for k in CellArrays._fields}

    def kernel_arrays(self) -> CellArrays:
        """The statistics as the kernels take them (the arrays themselves)."""
        return CellArrays(*(getattr(self, k) for k in CellArrays._fields))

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
        """A deep copy."""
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

    ``ground_m``: ground height per cell (world z, m; NaN or inf unknown), ``obst_max_m``: the
    highest obstacle point above it per cell (m, ``-inf`` none), both ``grid.shape``.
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
    z = np.zeros(grid.shape, np.int64)
    g = np.asarray(ground_m, dtype=np.float64)
    ok = np.isfinite(g)
    inf = np.full(grid.shape, np.inf)
    cells = CellArrays(z + 1, z, z, np.zeros(grid.shape), np.where(ok, g, 0.0), ok.astype(np.int64),
                       np.asarray(obst_max_m, dtype=np.float64), z, inf, -inf, z, inf, inf, inf, z, z)
    rule = LayerRule(math.inf, 1.0, d, max(1, int(round(config.robot_radius_m / d))), config.step_max_m,
                     math.tan(math.radians(config.max_slope_deg)), _inflation(config.robot_radius_m, d), 2.0)
    return map_layers(tuple(cells), np.where(ok, g, np.nan), np.zeros((0, 0)), tuple(rule))[3]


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
    g = as_float_array("goal_xy_m", goal_xy_m).ravel()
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
                          tuple(Cone(bool(gc.cone_slope_deg < 90.0),
                                     math.tan(math.radians(min(gc.cone_slope_deg, 89.9))) * stats.grid.resolution_m,
                                     float(DH0_M))))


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
    cells = stats.kernel_arrays()
    cb = config.cover.cell_base_max_m
    if math.isfinite(cb):
        # cover returns high above the fused ground near them: an overhang seen over a wrong scan ground
        high = high_cover_cells(stats.zcov_min, gz, int(math.ceil(_CELL_BASE_RADIUS_M / d - 1e-9)), float(cb))
        if high.any():
            cells = cells._replace(n_cover=np.where(high, 0, stats.n_cover))
    gw = float(GROUND_WEIGHT)
    block_cover = np.zeros((0, 0))
    if t.cover_blocks and not t.completion_blocks and stats.fill_w.any():
        # cells block by the cover of their returns only, completed disc weights left out
        block_cover = completion_free_cover(tuple(cells), gw)
    # the fused obstacles (an obstacle measured against a scan's wrong, canopy ground: its lowest
    # return lies above the body over the fused ground), the base layers and the other per-cell
    # layers in one pass
    rule = LayerRule(float(t.robot_height_m + t.clearance_m), gw, d, max(1, int(round(t.robot_radius_m / d))),
                     t.step_max_m, math.tan(math.radians(t.max_slope_deg)), _inflation(t.robot_radius_m, d),
                     float(config.shelter_cover_min) if t.cover_blocks else 2.0)
    height, cover, ground, trav, obstacle, count, underside, top_unseen = map_layers(tuple(cells), gz, block_cover,
                                                                                     tuple(rule))
    shel = stamp_shelter(cover, stats.n_all, float(config.shelter_cover_min), config.shelter_radius_m / d)
    layers = {"height": height, "cover": cover, "shelter": shel, "traversable": trav, "ground": ground,
              "obstacle": obstacle, "count": count, "underside": underside, "top_unseen": top_unseen}
    if goal_xy_m is not None:
        layers.update(goal_layers(grid, goal_xy_m))
    return MultiMap(grid, layers)


# ---- kernels ------------------------------------------------------------------------------


class ScanRule(NamedTuple):
    """The settings of :func:`accumulate_scan` (world, m): the sensor's ``ox, oy`` and ``oz``
    (NaN unknown), the cover points' ``push`` along their ray (0: none), the cover band's top
    ``band_m``, the top ``obst_hi_m`` of a body-height obstacle and the robot's step ``step_m``."""

    ox: float
    oy: float
    oz: float
    push: float
    band_m: float
    obst_hi_m: float
    step_m: float


class LayerRule(NamedTuple):
    """The settings of :func:`map_layers`: an obstacle whose lowest return lies more than ``top_m``
    (m) above the fused ground is dropped; ground points weigh ``ground_weight`` in the cover
    density; cells of ``d`` m; the slope is measured over ``k`` cells and blocks above
    ``tan_slope``; an obstacle above ``step_max`` (m) blocks, and so does cover of at least
    ``cover_block`` (``> 1``: never); blocked cells are inflated by the bool disk ``inflate``."""

    top_m: float
    ground_weight: float
    d: float
    k: int
    step_max: float
    tan_slope: float
    inflate: np.ndarray
    cover_block: float


@nb.njit(cache=True)
def accumulate_scan(scan, skip_band, grid, rule, cells):
    """One pass: cell of each point (GridSpec rule), cover points pushed ``push`` m
    along the ray from ``(ox, oy)`` for the cover counts (``push = 0``: no push),
    and the per-cell statistics of :class:`~encomp.perception.layers.CellStats`; the cover
    band tests ``band_h``.
    Points with ``skip_band`` set do not enter the cover counts (their object's footprint is
    stamped instead, see :func:`~encomp.perception.columns.stamp_discs`). ``zmin_ng``: lowest z
    of the non-ground points above the ground (``inf`` none). When ``oz`` (the sensor's
    z) is finite, ``zmax_up`` gets the highest z of the returns above it and
    ``n_orig`` counts the returns (see ``CellStats.zmax_up``). ``g_min``: lowest z of
    the ground points (``inf`` none). ``zobs_min``: lowest z of the points more than
    ``step_m`` and at most ``obst_hi_m`` above the ground (``inf`` none). ``zcov_min``:
    lowest z of the non-ground cover points, in the (pushed) cell they count in
    (``inf`` none). Returns the number of points outside.

    ``scan``: a :class:`~encomp.perception.numeric.ScanPoints`; ``skip_band`` ``(N,)`` bool;
    ``grid``: a :class:`~encomp.perception.numeric.CellGrid`; ``rule``: a :class:`ScanRule`;
    ``cells``: the :class:`CellArrays` added to (in place).
    """
    points, hag, band_h, is_ground, is_cover = scan
    x0, y0, d, nx, ny, snap = grid
    ox, oy, oz, push, band_m, obst_hi_m, step_m = rule
    (n_all, n_band, n_cover, zmax, g_sum, g_n, obst_max, n_band_ground, zmin_ng, zmax_up, n_orig, g_min, zobs_min,
     zcov_min, fill_w, fill_g) = cells
    n_out = 0
    has_oz = np.isfinite(oz)
    idd = exact_recip(d)
    # Fewer random memory accesses per point (the cells of a cloud in random order miss the
    # cache): a plain ground point (inside, in the band, not cover, not skipped) adds one to
    # n_all, n_band, n_band_ground and g_n of its cell, so the first three are added from
    # g_n's increase after the pass; n_orig counts what n_all counts when oz is known. The
    # sums (g_sum) still run in cloud order per cell: the results are those of a plain pass.
    all_before = n_all.copy() if has_oz else n_all
    gn_before = g_n.copy()
    for k in range(points.shape[0]):
        x = points[k, 0]
        y = points[k, 1]
        z = points[k, 2]
        i = int(np.floor(divide(x - x0, d, idd) + snap))
        j = int(np.floor(divide(y - y0, d, idd) + snap))
        inside = i >= 0 and i < nx and j >= 0 and j < ny
        h = hag[k]
        isg = is_ground[k]
        band = band_h[k] <= band_m and not skip_band[k]
        cov = is_cover[k]
        if inside:
            if z > zmax[i, j]:
                zmax[i, j] = z
            if has_oz and z > oz and z > zmax_up[i, j]:
                zmax_up[i, j] = z
            if isg:
                g_sum[i, j] += z
                g_n[i, j] += 1
                if z < g_min[i, j]:
                    g_min[i, j] = z
                if band and not cov:
                    continue
                # not a plain ground point: take back what the pass after adds for it
                n_band[i, j] -= 1
                n_band_ground[i, j] -= 1
            else:
                n_all[i, j] += 1
                if h > 0.0:
                    if z < zmin_ng[i, j]:
                        zmin_ng[i, j] = z
                    if h <= obst_hi_m:
                        if h > obst_max[i, j]:
                            obst_max[i, j] = h
                        if h > step_m and z < zobs_min[i, j]:
                            zobs_min[i, j] = z
        else:
            n_out += 1
        if band:
            bi = i
            bj = j
            if cov and push > 0.0:
                dx = x - ox
                dy = y - oy
                r = np.sqrt(dx * dx + dy * dy)
                if r > 1e-9:
                    bi = int(np.floor(divide(x + push * dx / r - x0, d, idd) + snap))
                    bj = int(np.floor(divide(y + push * dy / r - y0, d, idd) + snap))
            if bi >= 0 and bi < nx and bj >= 0 and bj < ny:
                n_band[bi, bj] += 1
                if cov:
                    n_cover[bi, bj] += 1
                    if not isg and z < zcov_min[bi, bj]:
                        zcov_min[bi, bj] = z
                elif isg:
                    n_band_ground[bi, bj] += 1
    for i in range(nx):
        for j in range(ny):
            dg = g_n[i, j] - gn_before[i, j]
            n_all[i, j] += dg
            n_band[i, j] += dg
            n_band_ground[i, j] += dg
            if has_oz:
                n_orig[i, j] += n_all[i, j] - all_before[i, j]
    return n_out


@nb.njit(cache=True)
def map_layers(cells, gz, block_cover, rule):
    """The fused obstacles (``obst_max`` without the cells whose lowest obstacle return
    ``zobs_min`` lies more than ``top_m`` above the fused ground ``gz``), the
    height, cover, ground and traversability layers on them (ground: ``gz``, NaN unknown) and the
    ``obstacle``, ``count``, ``underside`` and ``top_unseen`` layers of
    :func:`encomp.perception.layers.build_layers` in one pass over the cells: returns ``height,
    cover, ground, trav, obstacle, count, underside, top_unseen``, each ``(nx, ny)``.

    ``cells``: the :class:`CellArrays`; ``gz`` ``(nx, ny)``; ``rule``: a :class:`LayerRule`. Cover is
    ``n_cover / (n_band − (1 − ground_weight)·n_band_ground)`` (0 where the band holds ground points
    only and ``ground_weight`` is 0); the cells blocked by cover test ``block_cover`` when it has the
    grid's shape (NaN: not blocked), else the cover layer (see :func:`block_inflate`).
    """
    (n_all, n_band, n_cover, zmax, g_sum, g_n, obst_max, n_band_ground, zmin_ng, zmax_up, n_orig, g_min, zobs_min,
     zcov_min, fill_w, fill_g) = cells
    top_m, ground_weight = rule[0], rule[1]
    nx, ny = n_all.shape
    height = np.empty((nx, ny))
    cover = np.empty((nx, ny))
    ground = np.empty((nx, ny))
    trav = np.empty((nx, ny))
    obst = np.empty((nx, ny))
    obstacle = np.empty((nx, ny))
    count = np.empty((nx, ny))
    underside = np.empty((nx, ny))
    top_unseen = np.empty((nx, ny))
    gw1 = 1.0 - ground_weight
    for i in range(nx):
        for j in range(ny):
            g = gz[i, j]
            known = not np.isnan(g)
            o = obst_max[i, j]
            zo = zobs_min[i, j]
            # an obstacle whose lowest return lies above the body over the fused ground: dropped
            o = -np.inf if (known and zo < np.inf and zo - g > top_m) else o
            obst[i, j] = o
            na = n_all[i, j]
            height[i, j] = zmax[i, j] if na > 0 else np.nan
            nb_ = n_band[i, j]
            den = nb_ - gw1 * n_band_ground[i, j]
            c = n_cover[i, j] / (den if den > 0 else 1.0)
            cover[i, j] = (c if den > 0 else 0.0) if nb_ > 0 else np.nan
            ground[i, j] = g
            trav[i, j] = 1.0 if known else np.nan
            obstacle[i, j] = o if np.isfinite(o) else (0.0 if na > 0 else np.nan)
            count[i, j] = na
            u = zmin_ng[i, j]
            underside[i, j] = u if np.isfinite(u) else np.nan
            top_unseen[i, j] = (1.0 if zmax_up[i, j] >= zmax[i, j] else 0.0) if n_orig[i, j] > 0 else np.nan
    block_inflate(ground, obst, cover, block_cover, rule, trav)
    return height, cover, ground, trav, obstacle, count, underside, top_unseen


@nb.njit(cache=True)
def block_inflate(ground, obst_max, cover, block_cover, rule, trav):
    """The blocked cells (body-height obstacle above ``rule.step_max``, cover at least
    ``rule.cover_block``, ground slope over ``rule.k`` cells steeper than ``rule.tan_slope``)
    stamped into ``trav`` as 0 with the ``rule.inflate`` disk (in place); all arrays ``(nx, ny)``
    but ``block_cover`` (``(0, 0)``: the cover layer blocks), ``rule`` a :class:`LayerRule`."""
    _, _, d, k, step_max, tan_slope, inflate, cover_block = rule
    nx, ny = ground.shape
    blocked = np.empty((nx, ny), dtype=np.bool_)
    own = block_cover.shape[0] == nx and block_cover.shape[1] == ny
    c2 = 2 * k * d
    c1 = k * d
    ic2 = exact_recip(c2)
    ic1 = exact_recip(c1)
    t2 = tan_slope * tan_slope
    for i in range(nx):
        for j in range(ny):
            # selects, not branches (unknown ground comes in patches the predictor misses)
            cb = block_cover[i, j] if own else cover[i, j]
            hard = (obst_max[i, j] > step_max) | (cb >= cover_block)  # NaN-safe
            g = ground[i, j]
            s2 = 0.0
            for axis in range(2):
                if axis == 0:
                    lo = ground[max(i - k, 0), j] if i - k >= 0 else np.nan
                    hi = ground[min(i + k, nx - 1), j] if i + k < nx else np.nan
                else:
                    lo = ground[i, max(j - k, 0)] if j - k >= 0 else np.nan
                    hi = ground[i, min(j + k, ny - 1)] if j + k < ny else np.nan
                lv = not np.isnan(lo)
                hv = not np.isnan(hi)
                s_both = divide(abs(hi - lo), c2, ic2)
                s_lo = divide(abs(g - lo), c1, ic1)
                s_hi = divide(abs(hi - g), c1, ic1)
                s = s_both if (lv & hv) else (s_lo if lv else (s_hi if hv else 0.0))
                s2 += s * s
            blocked[i, j] = hard | ((not np.isnan(g)) & (s2 > t2))
    r = inflate.shape[0] // 2
    for i in range(nx):
        for j in range(ny):
            if blocked[i, j]:
                for a in range(-r, r + 1):
                    ii = i + a
                    if ii < 0 or ii >= nx:
                        continue
                    for b in range(-r, r + 1):
                        jj = j + b
                        if jj < 0 or jj >= ny:
                            continue
                        if inflate[a + r, b + r]:
                            trav[ii, jj] = 0.0


@nb.njit(cache=True)
def fused_ground_z(g_sum, g_n, g_min, spread, cone):
    """Fused ground per cell (NaN unknown): the mean of the ground points, their lowest
    where they span more than ``spread`` (m); with ``cone.on`` (a :class:`~encomp.perception.ground.Cone`),
    cells above the slope cone (:func:`~encomp.perception.ground.cone_envelope`) by more than
    ``cone.dh0`` are unknown. All arrays ``(nx, ny)``."""
    on, rise_per_cell, dh0 = cone
    nx, ny = g_n.shape
    z = np.full((nx, ny), np.inf)
    for i in range(nx):
        for j in range(ny):
            if g_n[i, j] > 0:
                m = g_sum[i, j] / g_n[i, j]
                z[i, j] = g_min[i, j] if m - g_min[i, j] > spread else m
    ref = cone_envelope(z, rise_per_cell) if on else z
    for i in range(nx):
        for j in range(ny):
            v = z[i, j]
            z[i, j] = v if (v < np.inf and v - ref[i, j] <= dh0) else np.nan
    return z


@nb.njit(cache=True)
def high_cover_cells(zcov_min, gz, k, max_above):
    """Cells whose lowest cover return lies more than ``max_above`` m above the lowest known
    ground ``gz`` (NaN unknown) of the ``(2k+1)²`` cells around them (bool; False where
    either is unknown)."""
    nx, ny = zcov_min.shape
    out = np.zeros((nx, ny), dtype=np.bool_)
    for i in range(nx):
        for j in range(ny):
            zc = zcov_min[i, j]
            if not zc < np.inf:
                continue
            g = np.inf
            for a in range(max(i - k, 0), min(i + k + 1, nx)):
                for b in range(max(j - k, 0), min(j + k + 1, ny)):
                    v = gz[a, b]
                    if v < g:  # NaN compares False
                        g = v
            if g < np.inf and zc - g > max_above:
                out[i, j] = True
    return out


@nb.njit(cache=True)
def completion_free_cover(cells, ground_weight):
    """Cover density without the round-completion weights (NaN where no band point is
    left; see ``TraversabilityConfig.completion_blocks``) of the :class:`CellArrays` ``cells``:
    ``(nx, ny)``."""
    (n_all, n_band, n_cover, zmax, g_sum, g_n, obst_max, n_band_ground, zmin_ng, zmax_up, n_orig, g_min, zobs_min,
     zcov_min, fill_w, fill_g) = cells
    nx, ny = n_band.shape
    out = np.empty((nx, ny))
    gw1 = 1.0 - ground_weight
    for i in range(nx):
        for j in range(ny):
            nb_ = n_band[i, j] - fill_w[i, j]
            if nb_ > 0:
                nc_ = n_cover[i, j] - fill_w[i, j] - fill_g[i, j]
                den = nb_ - gw1 * (n_band_ground[i, j] + fill_g[i, j])
                out[i, j] = nc_ / den if den > 0 else 0.0
            else:
                out[i, j] = np.nan
    return out


@nb.njit(cache=True)
def stamp_shelter(cover, n_all, cover_min, radius_cells):
    """``max`` over cover cells within the radius of ``c_k · (1 − dist/radius)``;
    NaN where unobserved and nothing stamped, 0 where observed and nothing near."""
    nx, ny = cover.shape
    out = np.zeros((nx, ny))
    r = int(np.floor(radius_cells))
    # the falloff 1 − dist/radius of each offset, once (the same values as per stamp)
    fall = np.empty((2 * r + 1, 2 * r + 1))
    inside = np.empty((2 * r + 1, 2 * r + 1), dtype=np.bool_)
    for a in range(-r, r + 1):
        for b in range(-r, r + 1):
            dist = np.sqrt(a * a + b * b)
            inside[a + r, b + r] = not (dist > radius_cells)
            fall[a + r, b + r] = 1.0 - dist / radius_cells
    for i in range(nx):
        for j in range(ny):
            c = cover[i, j]
            if not (c >= cover_min):  # NaN-safe
                continue
            for a in range(-r, r + 1):
                ii = i + a
                if ii < 0 or ii >= nx:
                    continue
                for b in range(-r, r + 1):
                    jj = j + b
                    if jj < 0 or jj >= ny:
                        continue
                    if not inside[a + r, b + r]:
                        continue
                    v = c * fall[a + r, b + r]
                    if v > out[ii, jj]:
                        out[ii, jj] = v
    for i in range(nx):
        for j in range(ny):
            if n_all[i, j] == 0 and out[i, j] <= 0:
                out[i, j] = np.nan
    return out
