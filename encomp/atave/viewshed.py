"""Line-of-sight visibility over a height map (stage layer: imports only the core).

Geometry
--------
``height_m[i, j]`` is the surface height of cell ``(i, j)`` (m, the perception
``height`` layer: max z per cell, NaN where unobserved). The observer stands at
the **centre of the cell** that contains ``observer_xy``; its eye is
``eye_height_m`` above that cell's surface. A target cell is seen when the
straight segment from the eye to a point ``target_height_m`` above the target
cell's surface (at the cell centre) passes above every cell between them.

Sight lines are walked along their major axis (one sample per crossed row or
column). ``sampling="nearest"`` (default) takes the nearest cell on the minor
axis (Bresenham-like): each sample is an occluder at its own cell height, so a
one-cell wall blocks diagonal sight lines too (maps of objects).
``sampling="linear"`` interpolates between the two cells the line passes
between (smooth terrain; this is what whitebox-workflows' viewshed does on a
DEM: IoU 0.99999 with ``method="exact"``). A sight line grazing an occluder
exactly counts as seen. Cells are within range when the horizontal
centre-to-centre distance is ``<= max_range_m``. With ``ground_m`` given,
observers and targets stand on it instead of on ``height_m``.

Unknown cells (NaN height) — the documented rule
-------------------------------------------------
* An unknown cell **never occludes** (open ground is assumed: for a robot that
  hides, assuming it can be seen is the safe error).
* As a target, an unknown cell's surface is taken as the **last known surface
  height met along the sight line** (the observer's own surface if none), i.e.
  unknown terrain is assumed to continue at the level seen before it.
* An observer on an unknown cell stands on the median known height within 3
  cells of it (the median of the whole map if none); an all-NaN map is an error.

Overhangs
---------
A 2.5-D height map makes a tree crown a solid column. With the optional
``ground_m`` (bare terrain the observers and targets stand on) and
``underside_m`` (lowest overhanging surface per cell, e.g. the canopy base; NaN
where the column is solid from the ground, e.g. a trunk or a wall) an
overhang cell blocks a sight line only where the line runs between its
underside and its top (or below its ground). ``method="exact"`` checks that per
line; the sweep keeps, per shared sight line, the hull of the blocked slope
intervals (it can only over-block targets whose slope falls between two
crowns' intervals).

Algorithms
----------
``method="sweep"`` (default, R2-style): ``rays_per_cell`` sight lines from the
observer to each cell on the border of the range box, each carrying a running
maximum slope; every cell takes the verdict of the line that passes closest to
its centre. ``O(n²)`` per observer (about 0.4 ms for a whole 200² map on one
core). ``method="exact"`` (R3-style): one sight line per target cell with the
same sampling rule; ``O(n³)``, the reference the sweep is measured against
(agreement 0.98-0.99 with one ray per border cell on rough terrain with
posts, 0.99 with two).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from encomp._validate import as_float_array
from encomp.errors import GridError, InputError
from encomp.grid import GridSpec

__all__ = ["viewshed", "viewshed_many", "line_of_sight", "observer_cells", "observer_ground_m"]

_METHODS = ("sweep", "exact")


# ----------------------------------------------------------------------------- kernels
@nb.njit(cache=True, inline="always")
def _sample(h, ci, cj, last):
    """(surface for target, occluder height or nan, updated last-known)."""
    z = h[ci, cj]
    if z != z:  # NaN: open ground at the last known level
        return last, np.nan, last
    return z, z, z


@nb.njit(cache=True, inline="always")
def _occ(h, ci, cj, fm, i_major, interp):
    """Occluder height where a sight line crosses row/column ``ci``/``cj``: the nearest
    cell, or (``interp``) linear between the two cells the line passes between."""
    if not interp:
        return h[ci, cj]
    nx, ny = h.shape
    m0 = int(math.floor(fm))
    fr = fm - m0
    if i_major:
        a = h[ci, m0]
        b = h[ci, min(m0 + 1, ny - 1)]
    else:
        a = h[m0, cj]
        b = h[min(m0 + 1, nx - 1), cj]
    if a != a:
        return b
    if b != b:
        return a
    return a + (b - a) * fr


@nb.njit(cache=True, inline="always")
def _border_endpoint(q, rays, i0, i1, j0, j1, ei, ej):
    """End (fractional cell) of sight line ``q``: ``rays`` lines per border cell of the
    box ``[i0, i1] × [j0, j1]``, walked counter-clockwise from ``(i0, j0)``."""
    p = q // rays
    fr = (q % rays) / rays
    if p < ei:
        return i0 + p + fr, float(j0)
    if p < ei + ej:
        return float(i1), j0 + (p - ei) + fr
    if p < 2 * ei + ej:
        return i1 - (p - ei - ej) - fr, float(j1)
    return float(i0), j1 - (p - 2 * ei - ej) - fr


@nb.njit(cache=True)
def _rays_general(h, gnd, under, has_under, oi, oj, z_eye, ground_o, tgt_h, range_c, off, interp, rays, i0, i1, j0, j1, r2, general):
    nmax = max(i1 - i0, j1 - j0) + 2
    inv_s = np.empty(nmax + 1)
    inv_s[0] = 0.0
    for s in range(1, nmax + 1):
        inv_s[s] = 1.0 / s
    ei = i1 - i0
    ej = j1 - j0
    nper = 2 * ei + 2 * ej
    # ``rays`` sight lines per border cell (endpoints spread along the border)
    for q in range(max(nper, 1) * rays):
        bi, bj = _border_endpoint(q, rays, i0, i1, j0, j1, ei, ej)
        di = bi - oi
        dj = bj - oj
        nf = max(abs(di), abs(dj))
        if nf < 0.5:
            continue
        n = int(nf + 1e-9)
        step_len = math.sqrt(di * di + dj * dj) / nf
        smax = min(n, int((range_c + 0.75) / step_len))
        max_t = -np.inf
        fl_lo = np.inf
        fl_hi = -np.inf
        last = ground_o
        if abs(di) >= abs(dj):
            stp = 1 if di > 0 else -1
            dfm = dj / nf
            fm = float(oj)
            for s in range(1, smax + 1):
                ci = oi + stp * s
                fm += dfm
                cj = int(fm + 0.5)
                o = abs(fm - cj)
                z = _occ(h, ci, cj, fm, True, interp)
                inv = inv_s[s]
                if general:
                    zg = gnd[ci, cj]
                    last = zg if zg == zg else last
                    tt = (last + tgt_h - z_eye) * inv
                else:
                    tt = (z + tgt_h - z_eye) * inv
                dm = cj - oj
                hid = not (tt >= max_t and s * s + dm * dm <= r2 and not (fl_lo <= tt <= fl_hi))
                old = off[ci, cj]
                # one float per cell: offset of the closest line so far, +4 when it says hidden
                off[ci, cj] = (o + 4.0 * hid) if o < (old - 4.0 * (old >= 4.0)) else old
                if has_under:
                    u = under[ci, cj]
                    if u == u:  # overhang: a floating slope interval, solid only at the ground
                        fl_lo = min(fl_lo, (u - z_eye) * inv)
                        fl_hi = max(fl_hi, (z - z_eye) * inv)
                        z = gnd[ci, cj]
                if z == z:
                    max_t = max(max_t, (z - z_eye) * inv)
        else:
            stp = 1 if dj > 0 else -1
            dfm = di / nf
            fm = float(oi)
            for s in range(1, smax + 1):
                cj = oj + stp * s
                fm += dfm
                ci = int(fm + 0.5)
                o = abs(fm - ci)
                z = _occ(h, ci, cj, fm, False, interp)
                inv = inv_s[s]
                if general:
                    zg = gnd[ci, cj]
                    last = zg if zg == zg else last
                    tt = (last + tgt_h - z_eye) * inv
                else:
                    tt = (z + tgt_h - z_eye) * inv
                dm = ci - oi
                hid = not (tt >= max_t and s * s + dm * dm <= r2 and not (fl_lo <= tt <= fl_hi))
                old = off[ci, cj]
                # one float per cell: offset of the closest line so far, +4 when it says hidden
                off[ci, cj] = (o + 4.0 * hid) if o < (old - 4.0 * (old >= 4.0)) else old
                if has_under:
                    u = under[ci, cj]
                    if u == u:  # overhang: a floating slope interval, solid only at the ground
                        fl_lo = min(fl_lo, (u - z_eye) * inv)
                        fl_hi = max(fl_hi, (z - z_eye) * inv)
                        z = gnd[ci, cj]
                if z == z:
                    max_t = max(max_t, (z - z_eye) * inv)


@nb.njit(cache=True)
def _rays_fast(h, oi, oj, z_eye, tgt_h, range_c, off, rays, i0, i1, j0, j1, r2):
    """The sweep's sight lines on a plain map (no NaN, no ground/underside layers, nearest)."""
    nmax = max(i1 - i0, j1 - j0) + 2
    inv_s = np.empty(nmax + 1)
    inv_s[0] = 0.0
    for s in range(1, nmax + 1):
        inv_s[s] = 1.0 / s
    ei = i1 - i0
    ej = j1 - j0
    nper = 2 * ei + 2 * ej
    # ``rays`` sight lines per border cell (endpoints spread along the border)
    for q in range(max(nper, 1) * rays):
        bi, bj = _border_endpoint(q, rays, i0, i1, j0, j1, ei, ej)
        di = bi - oi
        dj = bj - oj
        nf = max(abs(di), abs(dj))
        if nf < 0.5:
            continue
        n = int(nf + 1e-9)
        step_len = math.sqrt(di * di + dj * dj) / nf
        smax = min(n, int((range_c + 0.75) / step_len))
        max_t = -np.inf
        if abs(di) >= abs(dj):
            stp = 1 if di > 0 else -1
            dfm = dj / nf
            fm = float(oj)
            for s in range(1, smax + 1):
                ci = oi + stp * s
                fm += dfm
                cj = int(fm + 0.5)
                o = abs(fm - cj)
                z = h[ci, cj]
                inv = inv_s[s]
                t = (z - z_eye) * inv
                tt = t + tgt_h * inv
                dm = cj - oj
                hid = not (tt >= max_t and s * s + dm * dm <= r2)
                old = off[ci, cj]
                # one float per cell: offset of the closest line so far, +4 when it says hidden
                off[ci, cj] = (o + 4.0 * hid) if o < (old - 4.0 * (old >= 4.0)) else old
                max_t = max(max_t, t)
        else:
            stp = 1 if dj > 0 else -1
            dfm = di / nf
            fm = float(oi)
            for s in range(1, smax + 1):
                cj = oj + stp * s
                fm += dfm
                ci = int(fm + 0.5)
                o = abs(fm - ci)
                z = h[ci, cj]
                inv = inv_s[s]
                t = (z - z_eye) * inv
                tt = t + tgt_h * inv
                dm = ci - oi
                hid = not (tt >= max_t and s * s + dm * dm <= r2)
                old = off[ci, cj]
                # one float per cell: offset of the closest line so far, +4 when it says hidden
                off[ci, cj] = (o + 4.0 * hid) if o < (old - 4.0 * (old >= 4.0)) else old
                max_t = max(max_t, t)


@nb.njit(cache=True)
def _sweep_one(h, gnd, under, has_under, oi, oj, z_eye, ground_o, tgt_h, range_c, vis, off, interp=False, rays=1):
    """R2-style sweep of one observer into ``vis`` (uint8) using ``off`` (float32) as scratch.

    Only the range box of ``vis``/``off`` is written. Slopes are kept per sight
    line as ``(z - z_eye) / s`` (s = step count): the step length is constant
    along a line, so this orders samples exactly like the true slope. Overhangs
    (``under`` finite) add to one floating interval of blocked slopes per line
    (the hull of their [underside, top] slopes).
    """
    nx, ny = h.shape
    rc = int(math.floor(range_c))
    i0 = max(0, oi - rc)
    i1 = min(nx - 1, oi + rc)
    j0 = max(0, oj - rc)
    j1 = min(ny - 1, oj + rc)
    r2 = range_c * range_c
    general = interp  # the fast path needs: no NaN, targets stand on ``h`` itself
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            off[i, j] = 7.9  # "hidden, offset 3.9": any sight line beats it
            z = h[i, j]
            if z != z or gnd[i, j] != z:
                general = True
    off[oi, oj] = 0.0
    if general or has_under:
        _rays_general(h, gnd, under, has_under, oi, oj, z_eye, ground_o, tgt_h, range_c, off, interp, rays, i0, i1, j0, j1, r2, general)
    else:
        _rays_fast(h, oi, oj, z_eye, tgt_h, range_c, off, rays, i0, i1, j0, j1, r2)
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            vis[i, j] = off[i, j] < 4.0
    return i0, i1, j0, j1


@nb.njit(cache=True)
def _exact_one(h, gnd, under, has_under, oi, oj, z_eye, ground_o, tgt_h, range_c, vis, interp=False):
    """R3-style: one sight line per target cell (reference, O(n³)); overhangs exact."""
    nx, ny = h.shape
    rc = int(math.floor(range_c))
    r2 = range_c * range_c
    i0 = max(0, oi - rc)
    i1 = min(nx - 1, oi + rc)
    j0 = max(0, oj - rc)
    j1 = min(ny - 1, oj + rc)
    for ti in range(i0, i1 + 1):
        for tj in range(j0, j1 + 1):
            di = ti - oi
            dj = tj - oj
            if di * di + dj * dj > r2:
                vis[ti, tj] = 0
                continue
            n = max(abs(di), abs(dj))
            if n == 0:
                vis[ti, tj] = 1
                continue
            # target surface: last known ground along the line
            last = ground_o
            for s in range(1, n + 1):
                ci = int(math.floor(oi + di * s / n + 0.5))
                cj = int(math.floor(oj + dj * s / n + 0.5))
                zg = gnd[ci, cj]
                if zg == zg:
                    last = zg
            dt = math.sqrt(di * di + dj * dj)
            t_slope = (last + tgt_h - z_eye) / dt
            ok = True
            for s in range(1, n):
                fi = oi + di * s / n
                fj = oj + dj * s / n
                ci = int(math.floor(fi + 0.5))
                cj = int(math.floor(fj + 0.5))
                d = math.sqrt((fi - oi) ** 2 + (fj - oj) ** 2)
                if abs(di) >= abs(dj):
                    occ = _occ(h, ci, cj, fj, True, interp)
                else:
                    occ = _occ(h, ci, cj, fi, False, interp)
                if occ != occ:
                    continue
                if has_under:
                    u = under[ci, cj]
                    if u == u:
                        zl = z_eye + t_slope * d  # the sight line's height here
                        g = gnd[ci, cj]
                        if (u <= zl <= occ) or (g == g and zl < g):
                            ok = False
                            break
                        continue
                if (occ - z_eye) / d > t_slope:
                    ok = False
                    break
            vis[ti, tj] = 1 if ok else 0


@nb.njit(cache=True, parallel=True)
def _many_par(h, gnd, under, has_under, oij, z_eye, ground, tgt_h, range_c, exact, out, interp=False, rays=1):
    m = oij.shape[0]
    nx, ny = h.shape
    for k in nb.prange(m):
        off = np.empty((nx, ny), np.float32)
        if exact:
            _exact_one(h, gnd, under, has_under, oij[k, 0], oij[k, 1], z_eye[k], ground[k], tgt_h, range_c[k], out[k], interp)
        else:
            _sweep_one(h, gnd, under, has_under, oij[k, 0], oij[k, 1], z_eye[k], ground[k], tgt_h, range_c[k], out[k], off, interp, rays)


@nb.njit(cache=True)
def _many(h, gnd, under, has_under, oij, z_eye, ground, tgt_h, range_c, exact, out, interp=False, rays=1):
    # Serial on purpose: on a loaded 2-core machine a parallel region waits for
    # a descheduled thread (measured 4-8 ms for what takes 0.4 ms serially).
    m = oij.shape[0]
    nx, ny = h.shape
    off = np.empty((nx, ny), np.float32)
    for k in range(m):
        if exact:
            _exact_one(h, gnd, under, has_under, oij[k, 0], oij[k, 1], z_eye[k], ground[k], tgt_h, range_c[k], out[k], interp)
        else:
            _sweep_one(h, gnd, under, has_under, oij[k, 0], oij[k, 1], z_eye[k], ground[k], tgt_h, range_c[k], out[k], off, interp, rays)


@nb.njit(cache=True)
def _los_pairs(h, a, b, za, zb):
    """Sight line from point a (cell coords, z) to b, same sampling rule; (P,) bool."""
    p = a.shape[0]
    out = np.zeros(p, np.bool_)
    for k in range(p):
        oi, oj, ti, tj = a[k, 0], a[k, 1], b[k, 0], b[k, 1]
        di = ti - oi
        dj = tj - oj
        n = max(abs(di), abs(dj))
        ok = True
        if n > 0:
            for s in range(1, n):
                fi = oi + di * s / n
                fj = oj + dj * s / n
                ci = int(math.floor(fi + 0.5))
                cj = int(math.floor(fj + 0.5))
                occ = h[ci, cj]
                if occ == occ:
                    t = s / n
                    if occ > za[k] + (zb[k] - za[k]) * t:
                        ok = False
                        break
        out[k] = ok
    return out


# ----------------------------------------------------------------------------- validation
def _check_height(height_m, grid: GridSpec, name: str = "height_m") -> np.ndarray:
    if not isinstance(grid, GridSpec):
        raise GridError(f"grid must be a GridSpec, got {type(grid).__name__}")
    h = as_float_array(name, height_m)
    if h.shape != grid.shape:
        raise GridError(f"{name} has shape {h.shape}, grid needs {grid.shape}")
    h = np.ascontiguousarray(h)
    has_inf, all_nan = _inf_nan_scan(h.reshape(-1))  # one pass for both checks
    if has_inf:
        i, j = np.argwhere(np.isinf(h))[0]
        raise InputError(f"{name} must be finite or NaN (unknown), got {h[i, j]} at cell ({i}, {j})")
    if all_nan:
        raise InputError(f"{name} is NaN (unknown) everywhere: no ground to stand on")
    return h


@nb.njit(cache=True)
def _inf_nan_scan(a):
    """``(any ±inf, all NaN)`` of a flat float64 array (``all`` of an empty array is True)."""
    has_inf = False
    all_nan = True
    for k in range(a.shape[0]):
        v = a[k]
        if v == v:
            all_nan = False
            if v == np.inf or v == -np.inf:
                has_inf = True
                break
    return has_inf, all_nan and not has_inf


def _check_scalar(name: str, value, *, positive: bool = False, non_negative: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise InputError(f"{name} must be finite, got {value!r}")
    if positive and v <= 0:
        raise InputError(f"{name} must be > 0, got {value!r}")
    if non_negative and v < 0:
        raise InputError(f"{name} must be >= 0, got {value!r}")
    return v


def _per_observer(name: str, value, m: int, **kw) -> np.ndarray:
    a = as_float_array(name, value)
    if a.ndim == 0:
        return np.full(m, _check_scalar(name, value, **kw))
    a = a.ravel()
    if a.shape != (m,):
        raise InputError(f"{name} must be a scalar or have shape ({m},), got shape {np.shape(value)}")
    for k, v in enumerate(a):
        _check_scalar(f"{name}[{k}]", v, **kw)
    return a


def observer_cells(grid: GridSpec, observers_xy) -> np.ndarray:
    """``(M, 2)`` int64 cells of world points ``(M, 2)``; InputError if any is off the grid."""
    xy = as_float_array("observer_xy", observers_xy)
    if xy.ndim == 1:
        xy = xy[None, :]
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise InputError(f"observer_xy must have shape (2,) or (M, 2), got {np.shape(observers_xy)}")
    if not np.all(np.isfinite(xy)):
        raise InputError(f"observer_xy must be finite, got {xy[~np.all(np.isfinite(xy), axis=1)][0].tolist()}")
    ij = grid.world_to_cell(xy)
    ok = grid.in_bounds(ij)
    if not ok.all():
        k = int(np.argmin(ok))
        raise InputError(
            f"observer_xy[{k}] = {xy[k].tolist()} is outside the grid "
            f"x [{grid.x_min_m}, {grid.x_max_m}), y [{grid.y_min_m}, {grid.y_max_m})"
        )
    return ij


def _check_underside(underside_m, ground_m, grid: GridSpec) -> np.ndarray | None:
    if underside_m is None:
        return None
    if ground_m is None:
        raise InputError("underside_m needs ground_m (the free gap under an overhang reaches down to the ground)")
    u = as_float_array("underside_m", underside_m)
    if u.shape != grid.shape:
        raise GridError(f"underside_m has shape {u.shape}, grid needs {grid.shape}")
    if _inf_nan_scan(np.ascontiguousarray(u).reshape(-1))[0]:
        i, j = np.argwhere(np.isinf(u))[0]
        raise InputError(f"underside_m must be finite or NaN (solid column), got {u[i, j]} at cell ({i}, {j})")
    return u


def observer_ground_m(h: np.ndarray, ij: np.ndarray, median_m: float | None = None) -> np.ndarray:
    """Surface height under each observer cell ``(M,)``, m (NaN rule in the module doc).

    ``median_m``: ``np.nanmedian(h)`` when the caller already has it (it is only
    needed for an observer with no known cell within 3 cells, and costs a pass over the map)."""
    g = h[ij[:, 0], ij[:, 1]].copy()
    bad = np.isnan(g)
    if bad.any():
        med_all = median_m
        for k in np.flatnonzero(bad):
            i, j = ij[k]
            win = h[max(0, i - 3): i + 4, max(0, j - 3): j + 4]
            if np.isfinite(win).any():
                g[k] = float(np.nanmedian(win))
            else:
                if med_all is None:
                    med_all = float(np.nanmedian(h))
                g[k] = med_all
    return g


# ----------------------------------------------------------------------------- public
def viewshed_many(
    height_m,
    grid: GridSpec,
    observers_xy,
    eye_height_m,
    target_height_m: float,
    max_range_m,
    method: str = "sweep",
    parallel: bool = False,
    ground_m=None,
    underside_m=None,
    sampling: str = "nearest",
    rays_per_cell: int = 1,
) -> np.ndarray:
    """Visibility rasters of several observers.

    Args:
        height_m: ``(nx, ny)`` surface height per cell, m; NaN = unknown (module doc).
        grid: the grid of ``height_m``.
        observers_xy: ``(M, 2)`` observer positions in the grid's frame, m.
        eye_height_m: eye above the observer cell's surface, m (scalar or ``(M,)``).
        target_height_m: target point above each target cell's surface, m (>= 0).
        max_range_m: horizontal range, m (> 0; scalar or ``(M,)``).
        method: ``"sweep"`` (R2-style, default) or ``"exact"`` (R3-style reference).
        ground_m: optional ``(nx, ny)`` surface the observers and targets stand on, m
            (e.g. bare terrain under tree canopies); occluders are always ``height_m``.
            Default: ``height_m``. NaN cells follow the unknown-cell rule.
        underside_m: optional ``(nx, ny)`` lowest overhanging surface (canopy base), m;
            NaN where the column is solid from the ground (needs ``ground_m``).
        sampling: occluder height where a sight line crosses a row/column: ``"nearest"``
            cell (default: objects are cells, a one-cell wall blocks) or ``"linear"``
            between the two cells it passes between (smooth terrain: DEMs).
        rays_per_cell: sweep only: sight lines per border cell of the range box (2 halves
            the sweep's disagreement with ``"exact"`` at twice the cost).
        parallel: one numba thread per observer (faster on an idle multi-core machine,
            much slower on a loaded one: off by default).
    Returns:
        ``(M, nx, ny)`` bool: ``out[k, i, j]`` is True when cell ``(i, j)`` is seen by observer k.
    Raises:
        GridError on a shape/grid mismatch, InputError on an observer off the grid,
        non-positive range, negative target height, infinite heights or unknown method.
    """
    h = _check_height(height_m, grid)
    if method not in _METHODS:
        raise InputError(f"method must be one of {_METHODS}, got {method!r}")
    if sampling not in ("nearest", "linear"):
        raise InputError(f"sampling must be 'nearest' or 'linear', got {sampling!r}")
    if isinstance(rays_per_cell, bool) or not isinstance(rays_per_cell, (int, np.integer)) or not 1 <= rays_per_cell <= 16:
        raise InputError(f"rays_per_cell must be an int in [1, 16], got {rays_per_cell!r}")
    rays = int(rays_per_cell)
    ij = observer_cells(grid, observers_xy)
    m = len(ij)
    eye = _per_observer("eye_height_m", eye_height_m, m)
    rng = _per_observer("max_range_m", max_range_m, m, positive=True)
    th = _check_scalar("target_height_m", target_height_m, non_negative=True)
    gnd = h if ground_m is None else _check_height(ground_m, grid, "ground_m")
    under = _check_underside(underside_m, ground_m, grid)
    ground = observer_ground_m(gnd, ij)
    out = np.zeros((m,) + grid.shape, dtype=np.uint8)
    ij = ij.astype(np.int64)
    has_under = under is not None
    (_many_par if parallel else _many)(h, gnd, under if has_under else h, has_under, ij, ground + eye, ground, th,
                                       rng / grid.resolution_m, method == "exact", out, sampling == "linear", rays)
    return out.view(np.bool_)


def viewshed(
    height_m,
    grid: GridSpec,
    observer_xy,
    eye_height_m: float,
    target_height_m: float,
    max_range_m: float,
    method: str = "sweep",
    ground_m=None,
    underside_m=None,
    sampling: str = "nearest",
    rays_per_cell: int = 1,
) -> np.ndarray:
    """Visibility raster ``(nx, ny)`` bool of one observer at ``observer_xy`` (2,), m.

    See :func:`viewshed_many` for the arguments and the module doc for the
    geometry and the unknown-cell (NaN) rule.
    """
    xy = as_float_array("observer_xy", observer_xy)
    if xy.shape != (2,):
        raise InputError(f"observer_xy must have shape (2,), got {xy.shape}")
    return viewshed_many(height_m, grid, xy[None], eye_height_m, target_height_m, max_range_m, method,
                         ground_m=ground_m, underside_m=underside_m, sampling=sampling,
                         rays_per_cell=rays_per_cell)[0]


def line_of_sight(height_m, grid: GridSpec, a_xyz, b_xyz) -> np.ndarray:
    """Pairwise sight lines between 3-D points over the height map.

    Args:
        a_xyz, b_xyz: ``(P, 3)`` (or ``(3,)``) world points (z absolute, m); both ends must be on the grid.
    Returns:
        ``(P,)`` bool, True when no known cell strictly between the two end cells
        rises above the segment (sampled like the viewshed; symmetric in a and b
        up to the sampling of the major axis).
    """
    h = _check_height(height_m, grid)
    a = as_float_array("a_xyz", a_xyz)
    b = as_float_array("b_xyz", b_xyz)
    for name, v in (("a_xyz", a), ("b_xyz", b)):
        if v.ndim not in (1, 2) or v.shape[-1] != 3:
            raise InputError(f"{name} must have shape (3,) or (P, 3), got {v.shape}")
    a, b = a.reshape(-1, 3), b.reshape(-1, 3)
    if a.shape != b.shape:
        raise InputError(f"a_xyz and b_xyz must have the same shape, got {a.shape} and {b.shape}")
    ia = observer_cells(grid, a[:, :2])
    ib = observer_cells(grid, b[:, :2])
    return _los_pairs(h, ia, ib, a[:, 2].copy(), b[:, 2].copy())
