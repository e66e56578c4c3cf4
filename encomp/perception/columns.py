"""Thin round cover objects (trunks, poles) as fitted discs (stage layer).

A LiDAR sees a trunk's near face only; its points land in every cell the face crosses, including
cells the trunk barely touches. :func:`find_columns` fits a circle to each small group of cover
points, and the scan's statistics stamp the fitted disc instead of the points (see
``CoverConfig.column_max_radius_m``). The numba kernels follow.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np

from encomp.perception.clusters import dense_voxel_labels
from encomp.perception.config import PerceptionConfig
from encomp.perception.scan import ScanResult

__all__ = ["Columns", "find_columns", "Discs", "ColumnFit", "MIN_CELL_FRACTION"]

#: a fitted disc counts in the cells it covers at least this share of (4×4 sub-samples per cell;
#: the most covered cell when none reaches it): a 5 % sliver of a cell is not the object's
MIN_CELL_FRACTION = 0.25
#: cover points of the band join one column candidate when their xy cells (this size, m) touch
_LINK_M = 0.25
#: a column's circle fit: RMS radial residual at most ``_RMS_M + _RMS_REL·R`` (m), at least
#: ``_MIN_POINTS`` points
_RMS_M = 0.03
_RMS_REL = 0.1
_MIN_POINTS = 8


class Discs(NamedTuple):
    """Discs as the stamping kernels take them, all ``(K,)``: centres ``cx, cy`` (world, m),
    radii ``r`` (m) and the cover points ``weight`` each puts in a cell it covers."""

    cx: np.ndarray
    cy: np.ndarray
    r: np.ndarray
    weight: np.ndarray


class ColumnFit(NamedTuple):
    """Acceptance of a column's circle fit (:func:`circle_fits`): radius at most ``max_radius``
    (m), RMS radial residual at most ``rms_max + rms_rel·R`` (m), at least ``min_points`` points."""

    max_radius: float
    rms_max: float
    rms_rel: float
    min_points: int


@dataclass(frozen=True)
class Columns:
    """Thin round cover objects (trunks, poles) of one scan, found by :func:`find_columns`.

    Attributes:
        center_xy_m: ``(K, 2)`` fitted circle centres, world frame, m.
        radius_m: ``(K,)`` fitted radii, m.
        n_points: ``(K,)`` band cover points of each column.
        point_mask: ``(N,)`` bool over the scan's points: the point belongs to a column
            (it is then left out of the per-point cover counts).
    """

    center_xy_m: np.ndarray
    radius_m: np.ndarray
    n_points: np.ndarray
    point_mask: np.ndarray

    @classmethod
    def none(cls, n: int) -> "Columns":
        """No column, over a scan of ``n`` points."""
        return cls(np.zeros((0, 2)), np.zeros(0), np.zeros(0, np.int64), np.zeros(n, bool))


def find_columns(result: ScanResult, origin_xy_m, config: PerceptionConfig = PerceptionConfig()) -> Columns:
    """Thin round cover objects of a scan taken from sensor position ``origin_xy_m`` (world, m):
    circles of radius at most ``config.cover.column_max_radius_m`` fitted to the band's cover
    points, centred beyond them as seen from the sensor; none when that radius is 0."""
    cc = config.cover
    n = len(result.points)
    if cc.column_max_radius_m <= 0 or n == 0:
        return Columns.none(n)
    cand, x, y = band_cover_xy(result.is_cover, result.band_height_m, float(cc.band_m), result.points)
    if len(cand) < _MIN_POINTS:
        return Columns.none(n)
    lab, m = grid2_labels(x, y, float(_LINK_M))
    cx, cy, r, cnt, ok = circle_fits(x, y, lab, m, (float(origin_xy_m[0]), float(origin_xy_m[1])),
                                     tuple(ColumnFit(float(cc.column_max_radius_m), float(_RMS_M), float(_RMS_REL),
                                                     int(_MIN_POINTS))))
    mask = labelled_mask(n, cand, ok, lab)
    return Columns(np.column_stack([cx[ok], cy[ok]]), r[ok], cnt[ok].astype(np.int64), mask)


# ---- kernels ------------------------------------------------------------------------------


@nb.njit(cache=True)
def band_cover_xy(is_cover, band_h, band_m, points):
    """Indices ``(K,)`` (cloud order) of the cover points of the band (``band_h ≤ band_m``) and their
    x and y ``(K,)``, m."""
    n = is_cover.shape[0]
    idx = np.empty(n, dtype=np.int64)
    m = 0
    for k in range(n):
        idx[m] = k
        m += is_cover[k] & (band_h[k] <= band_m)
    idx = idx[:m].copy()
    x = np.empty(m)
    y = np.empty(m)
    for q in range(m):
        x[q] = points[idx[q], 0]
        y[q] = points[idx[q], 1]
    return idx, x, y


@nb.njit(cache=True)
def grid2_labels(x, y, cell_m):
    """8-connected components of the ``cell_m`` xy cells occupied by points ``x, y``.

    Returns ``(N,)`` int64 labels ``0..M-1`` and ``M``.
    """
    n = x.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64), 0
    x0 = x.min()
    y0 = y.min()
    vi = np.empty(n, dtype=np.int64)
    vj = np.empty(n, dtype=np.int64)
    vk = np.zeros(n, dtype=np.int64)
    mi = 0
    mj = 0
    for k in range(n):
        vi[k] = int((x[k] - x0) / cell_m)
        vj[k] = int((y[k] - y0) / cell_m)
        mi = max(mi, vi[k])
        mj = max(mj, vj[k])
    lab = dense_voxel_labels(vi, vj, vk, mi + 1, mj + 1, 1)
    return lab, int(lab.max()) + 1


@nb.njit(cache=True)
def circle_fits(x, y, lab, m, origin, fit):
    """Algebraic (Kåsa) circle fit of each labelled xy point set, and whether it is a column.

    Accepted (``ok``) when the set has ``min_points``, the radius is at most
    ``max_radius`` with an RMS radial residual of at most ``rms_max + rms_rel·R``,
    and the centre lies beyond the points as seen from the sensor ``(ox, oy)``
    (a return is on the near face of a solid), with ``origin = (ox, oy)`` (m) and ``fit`` a
    :class:`ColumnFit`. ``x, y, lab`` ``(N,)``: the points and their set ``0..m-1``. Returns
    ``cx, cy, r, n, ok``, each ``(m,)``.
    """
    ox, oy = origin
    max_radius, rms_max, rms_rel, min_points = fit
    cnt = np.zeros(m)
    sx = np.zeros(m)
    sy = np.zeros(m)
    for k in range(x.shape[0]):
        l = lab[k]
        cnt[l] += 1.0
        sx[l] += x[k]
        sy[l] += y[k]
    mx = sx / np.maximum(cnt, 1.0)
    my = sy / np.maximum(cnt, 1.0)
    suu = np.zeros(m)
    svv = np.zeros(m)
    suv = np.zeros(m)
    su3 = np.zeros(m)
    sv3 = np.zeros(m)
    suvv = np.zeros(m)
    svuu = np.zeros(m)
    for k in range(x.shape[0]):
        l = lab[k]
        u = x[k] - mx[l]
        v = y[k] - my[l]
        suu[l] += u * u
        svv[l] += v * v
        suv[l] += u * v
        su3[l] += u * u * u
        sv3[l] += v * v * v
        suvv[l] += u * v * v
        svuu[l] += v * u * u
    cx = np.full(m, np.nan)
    cy = np.full(m, np.nan)
    r = np.full(m, np.nan)
    ok = np.zeros(m, dtype=np.bool_)
    for l in range(m):
        if cnt[l] < min_points:
            continue
        det = suu[l] * svv[l] - suv[l] * suv[l]
        if det <= 1e-12 * (suu[l] + svv[l] + 1e-12) ** 2:
            continue  # collinear: a wall face, not a column
        b1 = 0.5 * (su3[l] + suvv[l])
        b2 = 0.5 * (sv3[l] + svuu[l])
        uc = (b1 * svv[l] - b2 * suv[l]) / det
        vc = (suu[l] * b2 - suv[l] * b1) / det
        r2 = uc * uc + vc * vc + (suu[l] + svv[l]) / cnt[l]
        cx[l] = mx[l] + uc
        cy[l] = my[l] + vc
        r[l] = np.sqrt(r2)
    res = np.zeros(m)
    for k in range(x.shape[0]):
        l = lab[k]
        if np.isnan(r[l]):
            continue
        d = np.sqrt((x[k] - cx[l]) ** 2 + (y[k] - cy[l]) ** 2) - r[l]
        res[l] += d * d
    for l in range(m):
        if np.isnan(r[l]) or r[l] > max_radius:
            continue
        rms = np.sqrt(res[l] / cnt[l])
        if rms > rms_max + rms_rel * r[l]:
            continue
        near = np.hypot(mx[l] - ox, my[l] - oy)
        if np.hypot(cx[l] - ox, cy[l] - oy) <= near:
            continue
        ok[l] = True
    return cx, cy, r, cnt, ok


@nb.njit(cache=True)
def labelled_mask(n, idx, ok, lab):
    """``(n,)`` bool: True at ``idx[q]`` where ``ok[lab[q]]``."""
    out = np.zeros(n, dtype=np.bool_)
    for q in range(idx.shape[0]):
        if ok[lab[q]]:
            out[idx[q]] = True
    return out


@nb.njit(cache=True)
def stamp_discs(discs, grid, min_fraction, n_band, n_cover):
    """Add ``weight[k]`` cover points (numerator and denominator) to each cell whose
    area is at least ``min_fraction`` inside disc ``k`` (4×4 sub-samples per cell;
    the most covered cell when none reaches it), in place on the ``(nx, ny)`` counts; ``discs``: a
    :class:`Discs`, ``grid``: a :class:`~encomp.perception.numeric.CellGrid`. Returns the number of
    cells stamped."""
    cx, cy, r, weight = discs
    x0, y0, d, nx, ny, snap = grid
    stamped = 0
    for k in range(cx.shape[0]):
        i_lo = int(np.floor((cx[k] - r[k] - x0) / d + snap))
        i_hi = int(np.floor((cx[k] + r[k] - x0) / d + snap))
        j_lo = int(np.floor((cy[k] - r[k] - y0) / d + snap))
        j_hi = int(np.floor((cy[k] + r[k] - y0) / d + snap))
        ni = i_hi - i_lo + 1
        nj = j_hi - j_lo + 1
        frac = np.zeros((ni, nj))
        r2 = r[k] * r[k]
        for a in range(ni):
            for b in range(nj):
                xs = x0 + (i_lo + a - snap) * d
                ys = y0 + (j_lo + b - snap) * d
                c = 0
                for p in range(4):
                    for q in range(4):
                        dx = xs + (p + 0.5) * 0.25 * d - cx[k]
                        dy = ys + (q + 0.5) * 0.25 * d - cy[k]
                        if dx * dx + dy * dy <= r2:
                            c += 1
                frac[a, b] = c / 16.0
        best = frac.max()
        thr = min_fraction if best >= min_fraction else best
        if thr <= 0.0:
            thr = 1e-9
            # a disc smaller than a sub-sample: its centre cell
            a0 = int(np.floor((cx[k] - x0) / d + snap)) - i_lo
            b0 = int(np.floor((cy[k] - y0) / d + snap)) - j_lo
            frac[a0, b0] = 1.0
        w = weight[k]
        for a in range(ni):
            ii = i_lo + a
            if ii < 0 or ii >= nx:
                continue
            for b in range(nj):
                jj = j_lo + b
                if jj < 0 or jj >= ny:
                    continue
                if frac[a, b] >= thr:
                    n_band[ii, jj] += w
                    n_cover[ii, jj] += w
                    stamped += 1
    return stamped
