"""Ground segmentation on uneven terrain (stage layer).

Not a global plane: a local lowest-point surface, cut by a slope-cone test (Vosselman 2000)
and refined with the mean of the ground points per cell. See
:class:`~encomp.perception.config.GroundConfig`. The numba kernels of each step follow
:func:`segment_ground`; surfaces are ``(nx, ny)`` arrays indexed ``[i, j]`` along world x, y.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np

from encomp.grid import SNAP_CELLS
from encomp.perception.config import GroundConfig
from encomp.perception.numeric import CellGrid, divide, exact_recip

__all__ = ["GroundResult", "segment_ground", "GROUND_MARGIN_M", "GROUND_TOLERANCE_M", "DH0_M"]

#: an object cell rises more than this above the ground around it (the slope-cone test), m:
#: above the robot's 0.2 m step, below the lowest cover (0.5 m)
DH0_M = 0.3
#: terrain slope assumed between a cell and the ground around it when the cell-minimum surface
#: is refined (the rise accepted across a cell), deg
_MAX_SLOPE_DEG = 35.0
#: a cell whose points span more than this in z (a facade whose base is shadowed, a trunk,
#: foliage) never defines the surface; its ground is filled from the nearest flat cell, m
_MAX_CELL_SPREAD_M = 1.0
#: a point at most this above the surface is ground, m
GROUND_TOLERANCE_M = 0.2
#: a point up to this far below the surface is ground (pits, noise); farther below, the surface
#: estimate is wrong there (a facade seen over an obstacle) and the point is not ground, m
_MAX_BELOW_M = 1.0
#: points within this (plus the slope rise across a cell) of the lowest-point surface enter the
#: per-cell mean that refines it, m: smaller than the ground tolerance so the foot of a bush or a
#: trunk does not lift the surface (forest cover IoU 0.630 / 0.639 at 0.2 / 0.1 m)
_REFINE_TOLERANCE_M = 0.1
#: how far beyond a map's bounds points are kept for the ground estimate, m
GROUND_MARGIN_M = 5.0


class Surface(NamedTuple):
    """A cell-centred surface as the kernels take it: ``z`` ``(nx, ny)`` heights (m) at the
    centres of ``c`` cells whose grid starts at world ``(x0, y0)``; point ``(x, y)`` lies in
    cell ``(int((x − x0)/c), int((y − y0)/c))``."""

    z: np.ndarray
    x0: float
    y0: float
    c: float


class Cone(NamedTuple):
    """The slope-cone test: with ``on``, a cell lying more than ``dh0`` (m) above the envelope
    ``min over cells c' of z[c'] + rise_per_cell · chamfer_distance`` is not ground."""

    on: bool
    rise_per_cell: float
    dh0: float


class HeightWindow(NamedTuple):
    """With ``on``, the non-ground points with ``min_m ≤ height above ground ≤ max_m`` (m)."""

    on: bool
    min_m: float
    max_m: float


@dataclass(frozen=True)
class GroundResult:
    """Ground segmentation of one cloud.

    Attributes:
        is_ground: ``(N,)`` bool, True for ground points.
        height_above_ground_m: ``(N,)`` z minus the ground surface under each point, m.
        surface: ``(nx, ny)`` ground height at the centres of ``cell_m`` cells
            starting at ``origin_xy_m`` (holes filled from the nearest ground cell);
            shape ``(0, 0)`` for an empty cloud.
        origin_xy_m: lower-left corner of the surface grid, m.
        cell_m: surface cell size, m.
    """

    is_ground: np.ndarray
    height_above_ground_m: np.ndarray
    surface: np.ndarray
    origin_xy_m: tuple[float, float]
    cell_m: float

    def height_at(self, xy_m: np.ndarray) -> np.ndarray:
        """Ground height (m) interpolated at world points ``(M, 2)``; NaN for an empty surface."""
        xy = np.ascontiguousarray(np.asarray(xy_m, dtype=np.float64).reshape(-1, 2))
        if self.surface.size == 0:
            return np.full(len(xy), np.nan)
        return bilinear(tuple(Surface(self.surface, self.origin_xy_m[0], self.origin_xy_m[1], self.cell_m)),
                        np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1]))


def segment_ground(points: np.ndarray, config: GroundConfig = GroundConfig(), prior=None) -> GroundResult:
    """Split ``points`` ``(N, 3)`` (finite, world frame, m) into ground and non-ground.

    The cloud is binned on a ``config.cell_m`` grid of per-cell minima. A cell may define the
    surface when its points span at most 1 m in z and it passes the slope-cone test
    (:class:`Cone`, ``config.cone_slope_deg``); the other cells are filled from the nearest
    such cell, the surface is re-estimated as the mean of the points near it, and a point is
    ground when it lies from 1 m below to :data:`GROUND_TOLERANCE_M` above the (bilinear)
    surface.

    Args:
        prior: optional ``(GridSpec, g_sum, g_n)``: sums and counts of ground-point
            z per cell from earlier scans (a fused map's ``CellStats``): their means
            join the cone test as observed ground and fill cells this scan
            could not tell, so a canopy seen over shadowed ground is not taken
            for ground where the ground was seen before.
    An empty cloud gives empty arrays and an empty surface.
    """
    return _segment(points, config, prior, None, None)[0]


def segment_and_split(points: np.ndarray, config: GroundConfig, prior, bounds_xy, window: bool,
                      min_h: float, max_h: float):
    """:func:`segment_ground` of ``points`` whose x, y bounds are ``bounds_xy = (xmin, xmax, ymin,
    ymax)`` (as computed, not padded), and the split of its non-ground points: returns
    ``(GroundResult, p_ng (M, 3), hag_ng (M,), inb (K,), p_in (K, 3))`` with ``inb`` the
    indices among the non-ground points with ``min_h ≤ hag ≤ max_h`` (with ``window``,
    else empty) and ``p_in`` those points."""
    return _segment(points, config, prior, bounds_xy, HeightWindow(bool(window), float(min_h), float(max_h)))


def _segment(points, config, prior, bounds_xy, split):
    n = len(points)
    c = config.cell_m
    if n == 0:
        g = GroundResult(np.zeros(0, bool), np.zeros(0), np.zeros((0, 0)), (0.0, 0.0), c)
        return g, np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3))
    points = np.ascontiguousarray(points)
    if bounds_xy is None:
        x0, y0, nx, ny, zmin, zmax = ground_bins(points, float(c))
    else:
        x0, y0, nx, ny, zmin, zmax = ground_bins_in(points, float(c), tuple(float(b) for b in bounds_xy))
    if isinstance(c, int):
        x0, y0 = int(x0), int(y0)  # floor(min / c)·c of an int cell size is an int (the origin's type)
    # Cells with a tall column of points (a facade seen over an obstacle, a
    # trunk, foliage) do not define the surface; their ground comes from the fill.
    observed, flat = flat_cells(zmin, zmax, float(_MAX_CELL_SPREAD_M))
    keep = flat if flat.any() else observed.copy()
    tan_s = math.tan(math.radians(_MAX_SLOPE_DEG))
    # Slope-cone test (Vosselman 2000): a cell is not ground when some observed
    # cell is lower by more than dh0 + tan(cone_slope)·distance. It needs no ground
    # all around, so a canopy or facade amid shadowed cells is caught as long as
    # some ground was seen within reach of the cone.
    prior_z = None
    if prior is not None:
        pgrid, g_sum, g_n = prior
        prior_z = sample_prior(tuple(CellGrid(x0, y0, c, nx, ny, 0.0)),
                               tuple(CellGrid(pgrid.x_min_m, pgrid.y_min_m, pgrid.resolution_m, pgrid.nx, pgrid.ny,
                                              SNAP_CELLS)), g_sum, g_n)
        if not np.isfinite(prior_z).any():
            prior_z = None
    cone = config.cone_slope_deg < 90.0
    base, seed = first_surface(zmin, observed, keep, prior_z if prior_z is not None else np.zeros((0, 0)),
                               tuple(Cone(cone, math.tan(math.radians(config.cone_slope_deg)) * c if cone else 0.0,
                                          float(DH0_M))))
    surface1 = _fill_nearest(base, seed)

    # The cell minimum sits at the downhill edge: accept points up to the slope
    # rise across a cell, then re-estimate the surface as their per-cell mean.
    rise = slope_rise(surface1, float(c), float(tan_s))
    mean = candidate_mean(tuple(Surface(surface1, x0, y0, c)), rise, points, keep, _REFINE_TOLERANCE_M)
    valid = np.isfinite(mean)
    if valid.any():
        surface = fill_where(mean, valid)
    else:
        surface = surface1
    # Points a little below the surface (pits, noise) are ground; far below, the
    # surface there is wrong (a facade whose base was shadowed): not ground.
    surf = tuple(Surface(surface, x0, y0, c))
    if split is None:
        hag, is_ground = classify_points(surf, points, GROUND_TOLERANCE_M, _MAX_BELOW_M)
        return (GroundResult(is_ground, hag, surface, (x0, y0), c),)
    hag, is_ground, p_ng, hag_ng, inb, p_in = classify_split(surf, points, GROUND_TOLERANCE_M, _MAX_BELOW_M,
                                                             tuple(split))
    return GroundResult(is_ground, hag, surface, (x0, y0), c), p_ng, hag_ng, inb, p_in


def _fill_nearest(a: np.ndarray, valid: np.ndarray) -> np.ndarray:
    if valid.all():
        return a
    return chamfer_fill(a, valid)


# ---- kernels ------------------------------------------------------------------------------


@nb.njit(cache=True)
def ground_bins(points, c):
    """The ground grid of ``(N ≥ 1, 3)`` points: origin ``x0 = floor(min x / c)·c`` (same
    for y), the grid size the cell indices ``int((x − x0)/c)`` need and the per-cell
    minimum and maximum z (``inf`` / ``-inf`` where empty), in one pass after the bounds.
    Returns ``(x0, y0, nx, ny, zmin (nx, ny), zmax (nx, ny))``."""
    n = points.shape[0]
    xmin = points[0, 0]
    xmax = points[0, 0]
    ymin = points[0, 1]
    ymax = points[0, 1]
    for k in range(1, n):
        x = points[k, 0]
        y = points[k, 1]
        if x < xmin:
            xmin = x
        if x > xmax:
            xmax = x
        if y < ymin:
            ymin = y
        if y > ymax:
            ymax = y
    return ground_bins_in(points, c, (xmin, xmax, ymin, ymax))


@nb.njit(cache=True)
def ground_bins_in(points, c, bounds):
    """:func:`ground_bins` with the points' x and y bounds given, ``bounds = (xmin, xmax, ymin,
    ymax)`` (m)."""
    xmin, xmax, ymin, ymax = bounds
    n = points.shape[0]
    x0 = np.floor(xmin / c) * c
    y0 = np.floor(ymin / c) * c
    # (x − x0)/c is monotonic in x: the largest index is the one of the largest x
    nx = int((xmax - x0) / c) + 1
    ny = int((ymax - y0) / c) + 1
    lo = np.full((nx, ny), np.inf)
    hi = np.full((nx, ny), -np.inf)
    ic = exact_recip(c)
    for k in range(n):
        i = int(divide(points[k, 0] - x0, c, ic))
        j = int(divide(points[k, 1] - y0, c, ic))
        z = points[k, 2]
        # selects, not branches: the order of the points is random to the branch predictor
        a = lo[i, j]
        lo[i, j] = z if z < a else a
        b = hi[i, j]
        hi[i, j] = z if z > b else b
    return x0, y0, nx, ny, lo, hi


@nb.njit(cache=True)
def flat_cells(zmin, zmax, max_spread):
    """``observed`` (a return in the cell) and ``flat`` (observed, spread ``zmax − zmin`` at most
    ``max_spread``) of :func:`encomp.perception.ground.segment_ground`."""
    nx, ny = zmin.shape
    observed = np.empty((nx, ny), dtype=np.bool_)
    flat = np.empty((nx, ny), dtype=np.bool_)
    for i in range(nx):
        for j in range(ny):
            o = np.isfinite(zmin[i, j])
            observed[i, j] = o
            flat[i, j] = o and (zmax[i, j] - zmin[i, j] <= max_spread)
    return observed, flat


@nb.njit(cache=True)
def sample_prior(at, prior, g_sum, g_n):
    """Mean ground height of a fused map (``g_sum/g_n`` ``(pnx, pny)`` on the :class:`CellGrid`
    ``prior``) at the centres of the cells of ``at`` (a :class:`CellGrid`; its snap is not
    used); returns ``(at.nx, at.ny)``, NaN unknown."""
    x0, y0, c, nx, ny, _ = at
    px0, py0, pd, pnx, pny, snap = prior
    out = np.full((nx, ny), np.nan)
    ipd = exact_recip(pd)
    # the fused-map column of each column of the grid, once
    pjs = np.empty(ny, dtype=np.int64)
    for j in range(ny):
        y = y0 + (j + 0.5) * c
        pjs[j] = int(np.floor(divide(y - py0, pd, ipd) + snap))
    for i in range(nx):
        x = x0 + (i + 0.5) * c
        pi = int(np.floor(divide(x - px0, pd, ipd) + snap))
        if pi < 0 or pi >= pnx:
            continue
        for j in range(ny):
            pj = pjs[j]
            if pj < 0 or pj >= pny:
                continue
            if g_n[pi, pj] > 0:
                out[i, j] = g_sum[pi, pj] / g_n[pi, pj]
    return out


@nb.njit(cache=True)
def first_surface(zmin, observed, keep, prior_z, cone):
    """The cone test and the seed of the first surface of :func:`segment_ground` (in place on
    ``keep``): with ``cone.on`` (a :class:`Cone`), cells above the slope cone (:func:`cone_envelope`
    of the observed minima, and of ``prior_z`` where finite when it has ``zmin``'s shape; ``(0, 0)``:
    no prior) by more than ``cone.dh0`` are not kept. Returns ``(base, valid)``: the kept minima
    (else the prior where finite), 0 elsewhere, and where they are defined."""
    nx, ny = zmin.shape
    has_prior = prior_z.shape[0] == nx and prior_z.shape[1] == ny
    on, rise_per_cell, dh0 = cone
    if on:
        zc = np.empty((nx, ny))
        for i in range(nx):
            for j in range(ny):
                v = zmin[i, j] if observed[i, j] else np.inf
                if has_prior:
                    p = prior_z[i, j]
                    p = p if np.isfinite(p) else np.inf
                    v = np.fmin(v, p)
                zc[i, j] = v
        ref = cone_envelope(zc, rise_per_cell)
        for i in range(nx):
            for j in range(ny):
                if zmin[i, j] - ref[i, j] > dh0:
                    keep[i, j] = False
    base = np.empty((nx, ny))
    valid = np.empty((nx, ny), dtype=np.bool_)
    for i in range(nx):
        for j in range(ny):
            if keep[i, j]:
                base[i, j] = zmin[i, j]
                valid[i, j] = True
            elif has_prior and np.isfinite(prior_z[i, j]):
                base[i, j] = prior_z[i, j]
                valid[i, j] = True
            else:
                base[i, j] = 0.0
                valid[i, j] = False
    return base, valid


@nb.njit(cache=True)
def cone_envelope(z, rise_per_cell):
    """``ref[c] = min over cells c' of z[c'] + rise · chamfer_dist(c, c')`` (two raster passes).

    ``z`` holds ``inf`` where unobserved. Chamfer weights 1 and √2 (8-neighbour),
    which overestimates Euclidean distance by at most ~8 %, so the test it feeds is
    conservative (flags less).
    """
    nx, ny = z.shape
    ref = z.copy()
    a = rise_per_cell
    b = rise_per_cell * 1.4142135623730951
    for i in range(nx):
        for j in range(ny):
            v = ref[i, j]
            if i > 0:
                v = min(v, ref[i - 1, j] + a)
                if j > 0:
                    v = min(v, ref[i - 1, j - 1] + b)
                if j < ny - 1:
                    v = min(v, ref[i - 1, j + 1] + b)
            if j > 0:
                v = min(v, ref[i, j - 1] + a)
            ref[i, j] = v
    for i in range(nx - 1, -1, -1):
        for j in range(ny - 1, -1, -1):
            v = ref[i, j]
            if i < nx - 1:
                v = min(v, ref[i + 1, j] + a)
                if j > 0:
                    v = min(v, ref[i + 1, j - 1] + b)
                if j < ny - 1:
                    v = min(v, ref[i + 1, j + 1] + b)
            if j < ny - 1:
                v = min(v, ref[i, j + 1] + a)
            ref[i, j] = v
    return ref


@nb.njit(cache=True)
def chamfer_fill(values, valid):
    """Fill invalid cells with the value of the (chamfer-)nearest valid cell (two raster passes)."""
    nx, ny = values.shape
    big = 1e18
    dist = np.where(valid, 0.0, big)
    out = values.copy()
    b = 1.4142135623730951
    for i in range(nx):
        for j in range(ny):
            d = dist[i, j]
            v = out[i, j]
            if i > 0:
                if dist[i - 1, j] + 1.0 < d:
                    d = dist[i - 1, j] + 1.0
                    v = out[i - 1, j]
                if j > 0 and dist[i - 1, j - 1] + b < d:
                    d = dist[i - 1, j - 1] + b
                    v = out[i - 1, j - 1]
                if j < ny - 1 and dist[i - 1, j + 1] + b < d:
                    d = dist[i - 1, j + 1] + b
                    v = out[i - 1, j + 1]
            if j > 0 and dist[i, j - 1] + 1.0 < d:
                d = dist[i, j - 1] + 1.0
                v = out[i, j - 1]
            dist[i, j] = d
            out[i, j] = v
    for i in range(nx - 1, -1, -1):
        for j in range(ny - 1, -1, -1):
            d = dist[i, j]
            v = out[i, j]
            if i < nx - 1:
                if dist[i + 1, j] + 1.0 < d:
                    d = dist[i + 1, j] + 1.0
                    v = out[i + 1, j]
                if j > 0 and dist[i + 1, j - 1] + b < d:
                    d = dist[i + 1, j - 1] + b
                    v = out[i + 1, j - 1]
                if j < ny - 1 and dist[i + 1, j + 1] + b < d:
                    d = dist[i + 1, j + 1] + b
                    v = out[i + 1, j + 1]
            if j < ny - 1 and dist[i, j + 1] + 1.0 < d:
                d = dist[i, j + 1] + 1.0
                v = out[i, j + 1]
            dist[i, j] = d
            out[i, j] = v
    return out


@nb.njit(cache=True)
def fill_where(values, valid):
    """``values`` where ``valid``, else the value of the nearest valid cell (:func:`chamfer_fill`);
    NaN-free ``values`` expected where ``valid``."""
    nx, ny = values.shape
    base = np.empty((nx, ny))
    all_valid = True
    for i in range(nx):
        for j in range(ny):
            if valid[i, j]:
                base[i, j] = values[i, j]
            else:
                base[i, j] = 0.0
                all_valid = False
    return base if all_valid else chamfer_fill(base, valid)


@nb.njit(cache=True)
def slope_rise(surface, c, max_tan):
    """``min(|∇surface|, max_tan)·c`` with the gradient as ``numpy.gradient(surface, c)`` (central
    differences, one-sided at the rims, 0 along an axis of one cell)."""
    nx, ny = surface.shape
    out = np.empty((nx, ny))
    c2 = 2.0 * c
    ic = exact_recip(c)
    ic2 = exact_recip(c2)
    for i in range(nx):
        for j in range(ny):
            if nx > 1:
                if i == 0:
                    gx = divide(surface[1, j] - surface[0, j], c, ic)
                elif i == nx - 1:
                    gx = divide(surface[nx - 1, j] - surface[nx - 2, j], c, ic)
                else:
                    gx = divide(surface[i + 1, j] - surface[i - 1, j], c2, ic2)
            else:
                gx = 0.0
            if ny > 1:
                if j == 0:
                    gy = divide(surface[i, 1] - surface[i, 0], c, ic)
                elif j == ny - 1:
                    gy = divide(surface[i, ny - 1] - surface[i, ny - 2], c, ic)
                else:
                    gy = divide(surface[i, j + 1] - surface[i, j - 1], c2, ic2)
            else:
                gy = 0.0
            h = np.hypot(gx, gy)
            # numpy.minimum: NaN propagates
            out[i, j] = (h if (h <= max_tan or np.isnan(h)) else max_tan) * c
    return out


@nb.njit(cache=True)
def bilinear(surf, x, y):
    """Bilinear interpolation (linear extrapolation at the rim) of the :class:`Surface` ``surf``
    (no NaN) at points ``x, y`` ``(M,)`` (m); returns ``(M,)`` heights, m."""
    surface, x0, y0, c = surf
    nx, ny = surface.shape
    out = np.empty(x.shape[0])
    for k in range(x.shape[0]):
        u = (x[k] - x0) / c - 0.5
        v = (y[k] - y0) / c - 0.5
        # Clamp the interval, not the weights: points in the outer half cells are
        # extrapolated linearly, so a slope stays a slope up to the cloud's edge.
        i0 = min(max(int(np.floor(u)), 0), max(nx - 2, 0))
        j0 = min(max(int(np.floor(v)), 0), max(ny - 2, 0))
        fu = u - i0 if nx > 1 else 0.0
        fv = v - j0 if ny > 1 else 0.0
        i1 = min(i0 + 1, nx - 1)
        j1 = min(j0 + 1, ny - 1)
        out[k] = ((1 - fu) * (1 - fv) * surface[i0, j0] + fu * (1 - fv) * surface[i1, j0]
                  + (1 - fu) * fv * surface[i0, j1] + fu * fv * surface[i1, j1])
    return out


@nb.njit(cache=True, inline="always")
def _bilinear1(surf, ic, x, y):
    # one point of :func:`bilinear` (the same operations in the same order; ic: exact_recip(c))
    surface, x0, y0, c = surf
    nx, ny = surface.shape
    u = divide(x - x0, c, ic) - 0.5
    v = divide(y - y0, c, ic) - 0.5
    i0 = min(max(int(np.floor(u)), 0), max(nx - 2, 0))
    j0 = min(max(int(np.floor(v)), 0), max(ny - 2, 0))
    fu = u - i0 if nx > 1 else 0.0
    fv = v - j0 if ny > 1 else 0.0
    i1 = min(i0 + 1, nx - 1)
    j1 = min(j0 + 1, ny - 1)
    return ((1 - fu) * (1 - fv) * surface[i0, j0] + fu * (1 - fv) * surface[i1, j0]
            + (1 - fu) * fv * surface[i0, j1] + fu * fv * surface[i1, j1])


@nb.njit(cache=True)
def candidate_mean(surf, rise, points, keep, tol):
    """Per-cell mean z of the ground candidates: the points of ``(N, 3)`` ``points`` within
    ``tol + rise`` (m) of the bilinear :class:`Surface` ``surf`` in ``keep`` cells; ``(nx, ny)``,
    NaN where none."""
    surface, x0, y0, c = surf
    nx, ny = surface.shape
    s = np.zeros((nx, ny))
    cnt = np.zeros((nx, ny))
    ic = exact_recip(c)
    for k in range(points.shape[0]):
        i = int(divide(points[k, 0] - x0, c, ic))
        j = int(divide(points[k, 1] - y0, c, ic))
        if not keep[i, j]:
            continue
        g = _bilinear1(surf, ic, points[k, 0], points[k, 1])
        z = points[k, 2]
        if (z - g) <= tol + rise[i, j]:
            s[i, j] += z
            cnt[i, j] += 1.0
    out = np.full((nx, ny), np.nan)
    for i in range(nx):
        for j in range(ny):
            if cnt[i, j] > 0:
                out[i, j] = s[i, j] / cnt[i, j]
    return out


@nb.njit(cache=True)
def classify_points(surf, points, tol, below):
    """Height above the bilinear :class:`Surface` ``surf`` (m) and the ground flag
    (``-below ≤ hag ≤ tol``) of ``(N, 3)`` points: ``(hag (N,), is_ground (N,))``."""
    n = points.shape[0]
    hag = np.empty(n)
    isg = np.empty(n, dtype=np.bool_)
    ic = exact_recip(surf[3])
    for k in range(n):
        h = points[k, 2] - _bilinear1(surf, ic, points[k, 0], points[k, 1])
        hag[k] = h
        isg[k] = h <= tol and h >= -below
    return hag, isg


@nb.njit(cache=True)
def classify_split(surf, points, tol, below, window):
    """:func:`classify_points` and the non-ground split in one call: ``hag, is_ground``, the
    non-ground points ``(M, 3)`` and their heights ``(M,)``, and (with ``window.on``, a
    :class:`HeightWindow`) the indices ``(K,)`` among them with ``min_m ≤ hag ≤ max_m`` and those
    points ``(K, 3)``."""
    win, min_h, max_h = window
    n = points.shape[0]
    hag = np.empty(n)
    isg = np.empty(n, dtype=np.bool_)
    ic = exact_recip(surf[3])
    m = 0
    for k in range(n):
        h = points[k, 2] - _bilinear1(surf, ic, points[k, 0], points[k, 1])
        hag[k] = h
        g = (h <= tol) & (h >= -below)
        isg[k] = g
        m += not g
    # branch-free compaction (ground and non-ground come in random order): every point is
    # written at the next slot, which advances for the non-ground ones (one spare slot)
    p_buf = np.empty((m + 1, 3))
    h_buf = np.empty(m + 1)
    inb = np.empty(m + 1 if win else 1, dtype=np.int64)
    q = 0
    kk = 0
    for k in range(n):
        h = hag[k]
        p_buf[q, 0] = points[k, 0]
        p_buf[q, 1] = points[k, 1]
        p_buf[q, 2] = points[k, 2]
        h_buf[q] = h
        ng = not isg[k]
        if win:
            inb[kk] = q
            kk += ng & (h >= min_h) & (h <= max_h)
        q += ng
    p_ng = p_buf[:m]
    h_ng = h_buf[:m]
    inb = inb[:kk]
    p_in = np.empty((kk, 3))
    for t in range(kk):
        q = inb[t]
        p_in[t, 0] = p_ng[q, 0]
        p_in[t, 1] = p_ng[q, 1]
        p_in[t, 2] = p_ng[q, 2]
    return hag, isg, p_ng, h_ng, inb, p_in
