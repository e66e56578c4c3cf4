"""Round cover objects (bushes, shrubs, drums) completed from their visible arc (stage layer).

A LiDAR sees an object's near face only, so the cells of its far half and the ground under its
bulge read open or unknown. Per cover cluster, the band returns are binned by azimuth about the
sensor and the nearest return of each bin kept: for a convex object these lie on the near part of
its footprint's outline. A circle fitted to that arc gives the full disc, which the scan's
statistics stamp as cover (see ``CoverConfig.round_max_radius_m``). The numba kernels follow.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np

from encomp.grid import GridSpec
from encomp.perception.columns import MIN_CELL_FRACTION, Discs
from encomp.perception.config import PerceptionConfig
from encomp.perception.numeric import ScanPoints, cell_grid, divide, exact_recip, fast_atan2
from encomp.perception.scan import ScanResult

__all__ = ["RoundObjects", "find_round_objects", "round_cell_weights", "RoundCandidates", "RoundRule"]

#: azimuth bin of the silhouette, deg: two firings of the VLP-32C (0.2°), so each bin holds a return
#: (0.2° bins, one firing per bin, gave forest / mixed IoU 0.723 / 0.776 against 0.774 / 0.780)
_AZ_DEG = 0.4
#: the run of bins is split at more than this many empty bins
_GAP_BINS = 2
#: ... and at a range jump above this (a depth edge), m; a bin is *cut* when the cluster goes on
#: above the band no farther than this beyond the outline while the band's returns reach its top
_JUMP_M = 0.3
#: hysteresis of the split at an interior range maximum (two objects side by side), m
_KINK_M = 0.05
#: fewest bins of a fitted piece
_MIN_POINTS = 13
#: radius range of a fitted disc, m (the largest is ``CoverConfig.round_max_radius_m``)
_MIN_RADIUS_M = 0.3
#: RMS radial residual at most ``_RMS_M + _RMS_REL·R`` (m): a box corner seen diagonally fits a
#: circle with an RMS of ~0.1·R and is rejected
_RMS_M = 0.03
_RMS_REL = 0.02
#: the arc spans at least this about the centre, deg
_MIN_ARC_DEG = 60.0
#: the arc bows out of its chord by at least this many RMS residuals (a wall face never does)
_MIN_SAG_RMS = 3.0
#: a completed disc weighs this × (the piece's band points / disc cells) cover points per cell
_WEIGHT = 1.0
#: at most this share of a piece's bins may be cut (the outline may be the band's cut through a canopy)
_CUT_FRAC = 0.25
#: fewer than ``_BENEATH_MAX`` returns lie within ``_INNER_FRAC·R`` of the centre more than
#: ``_BENEATH_M`` below the object's lowest return (ground seen beneath the middle: an overhang)
_INNER_FRAC = 0.5
_BENEATH_M = 0.6
_BENEATH_MAX = 3


class RoundCandidates(NamedTuple):
    """The points :func:`round_discs` may fit: indices ``cover_idx`` ``(C,)`` of the scan's cover
    points, ``cover_label`` ``(N,)`` their cluster (``-1`` other points), ``exclude`` ``(N,)`` bool
    points left out (empty: none), ``eligible`` ``(M,)`` bool clusters, ``n_cand`` a bound on the
    eligible clusters' cover points."""

    cover_idx: np.ndarray
    cover_label: np.ndarray
    exclude: np.ndarray
    eligible: np.ndarray
    n_cand: int


class RoundRule(NamedTuple):
    """The settings of :func:`round_discs` (m, and rad for angles): the band's top ``band_m``, the
    azimuth bin ``az_step``, ``gap_bins``, ``jump_m``, ``kink_m``, ``min_points``, the radius range
    ``[min_radius, max_radius]``, the RMS bound ``rms_abs + rms_rel·R``, ``min_arc``,
    ``min_sag_rms`` and ``cut_frac`` (see the module constants)."""

    band_m: float
    az_step: float
    gap_bins: int
    jump_m: float
    kink_m: float
    min_points: int
    min_radius: float
    max_radius: float
    rms_abs: float
    rms_rel: float
    min_arc: float
    min_sag_rms: float
    cut_frac: float


@dataclass(frozen=True)
class RoundObjects:
    """Round cover objects (bushes, shrubs) of one scan completed from their visible arc,
    found by :func:`find_round_objects`.

    Attributes:
        center_xy_m: ``(K, 2)`` fitted circle centres, world frame, m.
        radius_m: ``(K,)`` fitted radii, m.
        n_points: ``(K,)`` band cover points of the fitted piece of each object.
    """

    center_xy_m: np.ndarray
    radius_m: np.ndarray
    n_points: np.ndarray

    @classmethod
    def none(cls) -> "RoundObjects":
        """No round object."""
        return cls(np.zeros((0, 2)), np.zeros(0), np.zeros(0, np.int64))


def find_round_objects(result: ScanResult, origin_xy_m, config: PerceptionConfig = PerceptionConfig(),
                       exclude=None) -> RoundObjects:
    """Round cover objects of a scan taken from sensor position ``origin_xy_m`` (world, m), completed
    from the visible arc of their footprint's outline (see ``CoverConfig.round_max_radius_m``);
    none when that is 0. ``exclude``: ``(N,)`` bool, points left out (the columns' points).

    A piece of the outline is accepted when its circle's radius lies in ``[0.3 m,
    round_max_radius_m]``, it fits well, its centre lies beyond the points, it spans at least 60°
    and bows out of its chord, few of its bins are cut by the band's top, and no ground is seen
    beneath the disc's middle (see the module constants)."""
    cc = config.cover
    n = len(result.points)
    if cc.round_max_radius_m <= 0 or n == 0:
        return RoundObjects.none()
    st = result.cluster_stats
    # every cover cluster: a bush beside a wall is one cluster with it, its arc a piece of the silhouette
    eligible = st.is_cover
    if not eligible.any():
        return RoundObjects.none()
    p = result.points
    lab = result.cover_label
    if lab is None:
        lab = np.full(n, -1, np.int32)
        lab[np.flatnonzero(~result.ground.is_ground)] = result.clusters.labels
        lab[~result.is_cover] = -1
    cand = RoundCandidates(np.flatnonzero(result.is_cover), lab, np.zeros(0, bool) if exclude is None else exclude,
                           eligible, int(st.n_points[eligible].sum()))
    rule = RoundRule(float(cc.band_m), math.radians(_AZ_DEG), int(_GAP_BINS), float(_JUMP_M), float(_KINK_M),
                     int(_MIN_POINTS), float(_MIN_RADIUS_M), float(cc.round_max_radius_m), float(_RMS_M),
                     float(_RMS_REL), math.radians(_MIN_ARC_DEG), float(_MIN_SAG_RMS), float(_CUT_FRAC))
    cx, cy, r, cnt, cl = round_discs(p, result.band_height_m, tuple(cand),
                                     (float(origin_xy_m[0]), float(origin_xy_m[1])), tuple(rule))
    if len(r):
        # ground seen beneath the disc's middle: an overhang (a canopy seen over a wrong ground), not a solid
        under = seen_beneath(p, (cx, cy, r), np.ascontiguousarray(st.bbox_min[cl, 2]), float(_INNER_FRAC),
                             float(_BENEATH_M))
        ok = under < _BENEATH_MAX
        cx, cy, r, cnt = cx[ok], cy[ok], r[ok], cnt[ok]
    return RoundObjects(np.column_stack([cx, cy]), r, cnt)


def round_cell_weights(result: ScanResult, rounds: RoundObjects, grid: GridSpec,
                       config: PerceptionConfig = PerceptionConfig()):
    """The cover points the completed discs put in the cells of ``grid``: ``(wcell, gcell)``, both
    ``grid.shape`` int64: each cell at least :data:`~encomp.perception.columns.MIN_CELL_FRACTION`
    inside a disc gets the disc's weight (its piece's band points spread over the disc, at least
    1), and the scan's ground returns of the band there (not already under cover) are counted in
    ``gcell`` (they lie under the object's overhang: cover points; the band is
    ``config.cover.band_m``). None when there is no disc."""
    if not len(rounds.radius_m):
        return None
    d = grid.resolution_m
    # the completed disc weighs like the object's points spread over it
    cells = np.maximum(1.0, np.pi * rounds.radius_m ** 2 / (d * d))
    w = np.maximum(1, np.round(_WEIGHT * rounds.n_points / cells)).astype(np.int64)
    cg = tuple(cell_grid(grid))
    wcell = np.zeros(grid.shape, np.int64)
    disc_cell_weights(tuple(Discs(np.ascontiguousarray(rounds.center_xy_m[:, 0]),
                                  np.ascontiguousarray(rounds.center_xy_m[:, 1]), rounds.radius_m, w)),
                      cg, float(MIN_CELL_FRACTION), wcell)
    # ground returns inside the footprint lie under the object's overhang: cover points there
    gcell = np.zeros(grid.shape, np.int64)
    scan = ScanPoints(result.points, result.ground.height_above_ground_m, result.band_height_m,
                      result.ground.is_ground, result.is_cover)
    ground_in_cells(tuple(scan), result.under_cover, float(config.cover.band_m), wcell, cg, gcell)
    return wcell, gcell


# ---- kernels ------------------------------------------------------------------------------


@nb.njit(cache=True)
def round_discs(points, band_h, cand, origin, rule):
    """Round cover objects completed from their visible arc (see ``CoverConfig.round_max_radius_m``).

    The candidates are the cover points (indices ``cover_idx``, ``cover_label``: their cluster) of the band
    (``band_h ≤ band_m``), not in ``exclude``, whose cluster is ``eligible`` (``(m,)``
    bool; ``n_cand`` bounds the number of its cover points; an empty ``exclude`` excludes
    nothing); a bin whose band returns reach within ``jump_m`` of the band's top and whose
    cluster has returns above the band no farther than ``jump_m`` beyond its outline return
    is marked as cut (see :func:`_split_fit`). Per cluster, the returns are binned by azimuth
    about the sensor ``(ox, oy)`` (``az_step`` rad) and the nearest return in xy of each bin
    kept: for a convex object these lie on the near boundary of its footprint (the xy
    outline, e.g. a bush's widest disk, whatever ring hit it). The run of bins is split at
    more than ``gap_bins`` empty bins, at a range jump above ``jump_m`` (a depth edge) and at
    an interior range maximum (``kink_m`` hysteresis: two objects side by side), and a
    circle is fitted to each piece of at least ``min_points`` (:func:`_fit_segment`): radius
    in ``[min_radius, max_radius]``, RMS residual at most ``rms_abs + rms_rel·R``, centre
    beyond the points, arc of at least ``min_arc`` rad about the centre, sagitta at least
    ``min_sag_rms`` RMS. Returns ``cx, cy, r, n`` (the candidate points in the accepted
    pieces' bins) and ``label`` (the cluster) of the accepted discs, each ``(K,)``.

    ``points`` ``(N, 3)``, ``band_h`` ``(N,)``; ``cand``: a :class:`RoundCandidates`; ``origin``:
    ``(ox, oy)``, m; ``rule``: a :class:`RoundRule` (angles in rad).
    """
    cover_idx, cover_label, exclude, eligible, n_cand = cand
    ox, oy = origin
    band_m, az_step, gap_bins, jump_m, _, min_points = rule[:6]
    n = points.shape[0]
    m = eligible.shape[0]
    idx = np.empty(n_cand, dtype=np.int64)
    lab = np.empty(n_cand, dtype=np.int64)
    rel = np.empty(n_cand)
    a0 = np.full(m, np.nan)
    amin = np.zeros(m)
    amax = np.zeros(m)
    nc = 0
    has_ex = exclude.shape[0] == n
    for c0 in range(cover_idx.shape[0]):
        k = cover_idx[c0]
        l = cover_label[k]
        if l < 0 or not eligible[l] or (has_ex and exclude[k]) or nc >= n_cand:
            continue
        # ~1e-5 rad error against 7e-3 rad bins
        a = fast_atan2(points[k, 1] - oy, points[k, 0] - ox)
        if np.isnan(a0[l]):
            a0[l] = a
        da = a - a0[l]
        if da > np.pi:
            da -= 2.0 * np.pi
        elif da < -np.pi:
            da += 2.0 * np.pi
        if da < amin[l]:
            amin[l] = da
        if da > amax[l]:
            amax[l] = da
        idx[nc] = k
        lab[nc] = l
        rel[nc] = da
        nc += 1
    off = np.zeros(m + 1, dtype=np.int64)
    for l in range(m):
        nbin = int((amax[l] - amin[l]) / az_step) + 1 if not np.isnan(a0[l]) else 0
        off[l + 1] = off[l] + nbin
    tot = off[m]
    best_r = np.full(tot, np.inf)
    best_k = np.full(tot, -1, dtype=np.int64)
    cnt = np.zeros(tot, dtype=np.int64)
    above_r = np.full(tot, np.inf)
    top_h = np.full(tot, -np.inf)
    for c in range(nc):
        k = idx[c]
        l = lab[c]
        b = off[l] + int((rel[c] - amin[l]) / az_step)
        dx = points[k, 0] - ox
        dy = points[k, 1] - oy
        r = dx * dx + dy * dy
        if band_h[k] > band_m:
            if r < above_r[b]:
                above_r[b] = r
            continue
        cnt[b] += 1
        if band_h[k] > top_h[b]:
            top_h[b] = band_h[k]
        if r < best_r[b]:
            best_r[b] = r
            best_k[b] = k
    cap = tot // max(min_points, 1) + 1
    out_cx = np.empty(cap)
    out_cy = np.empty(cap)
    out_r = np.empty(cap)
    out_i0 = np.empty(cap, dtype=np.int64)
    out_i1 = np.empty(cap, dtype=np.int64)
    out_l = np.empty(cap, dtype=np.int64)
    no = 0
    # the silhouette: one return per occupied bin, in azimuth order per cluster, with its bin's count
    xs = np.empty(max(tot, 1))
    ys = np.empty(max(tot, 1))
    rs = np.empty(max(tot, 1))
    cs = np.empty(max(tot, 1), dtype=np.int64)
    ab = np.zeros(max(tot, 1), dtype=np.bool_)
    ns = 0
    for l in range(m):
        seg0 = ns
        gap = 0
        for b in range(off[l], off[l + 1] + 1):
            end = b == off[l + 1]
            if not end and best_k[b] < 0:
                gap += 1
                if gap <= gap_bins:
                    continue
                end = True
            elif not end and ns > seg0 and abs(np.sqrt(best_r[b]) - rs[ns - 1]) > jump_m:
                end = True
            if end:
                if ns - seg0 >= min_points:
                    no0 = no
                    no = _split_fit((xs, ys, rs, ab), (seg0, ns), origin, rule,
                                    (out_cx, out_cy, out_r, out_i0, out_i1), no)
                    for t in range(no0, no):
                        out_l[t] = l
                seg0 = ns
                if b == off[l + 1] or best_k[b] < 0:
                    continue
            gap = 0
            k = best_k[b]
            xs[ns] = points[k, 0]
            ys[ns] = points[k, 1]
            rs[ns] = np.sqrt(best_r[b])
            cs[ns] = cnt[b]
            # the object goes on above the band no farther than this outline point: a cut, not its outline
            # and the bin's band returns reach the band's top (no gap: one surface cut by the band)
            ab[ns] = np.sqrt(above_r[b]) <= rs[ns] + jump_m and top_h[b] >= band_m - jump_m
            ns += 1
    out_n = np.zeros(no, dtype=np.int64)
    for t in range(no):
        for q in range(out_i0[t], out_i1[t]):
            out_n[t] += cs[q]
    return out_cx[:no], out_cy[:no], out_r[:no], out_n, out_l[:no]


@nb.njit(cache=True)
def _split_fit(sil, run, origin, rule, out, no):
    """Split the silhouette run ``i0..i1-1`` (``run = (i0, i1)``) at its interior range maxima (hysteresis
    ``kink_m``: a convex object's near outline has one range minimum, so a maximum between
    two minima is where two objects meet) and fit each piece (:func:`_fit_segment`) unless
    more than ``cut_frac`` of its bins hold returns of its cluster above the band
    (``cut_above``: the outline may be the band's cut through a taller object, a canopy).
    ``sil = (xs, ys, rs, cut_above)``: the silhouette's points, ranges and cut marks; ``out = (cx, cy,
    r, i0, i1)``: the accepted discs (and their run bounds), appended from index ``no``; returns the
    new count."""
    xs, ys, rs, cut_above = sil
    i0, i1 = run
    out_cx, out_cy, out_r, out_i0, out_i1 = out
    (band_m, az_step, gap_bins, jump_m, kink_m, min_points, min_radius, max_radius, rms_abs, rms_rel, min_arc, min_sag_rms,
     cut_frac) = rule
    start = i0
    lo = rs[i0]
    hi = rs[i0]
    hi_at = i0
    rising = False
    for k in range(i0 + 1, i1 + 1):
        cut = -1
        if k < i1:
            r = rs[k]
            if not rising:
                if r < lo:
                    lo = r
                elif r > lo + kink_m:
                    rising = True
                    hi = r
                    hi_at = k
            else:
                if r > hi:
                    hi = r
                    hi_at = k
                elif r < hi - kink_m:
                    cut = hi_at  # a range maximum between two minima
        if k == i1 or cut >= 0:
            e = i1 if cut < 0 else cut
            n_cut = 0
            for q in range(start, e):
                if cut_above[q]:
                    n_cut += 1
            if e - start >= min_points and no < out_cx.shape[0] and n_cut <= cut_frac * (e - start):
                ok, cx, cy, rr = _fit_segment(xs[start:e], ys[start:e], e - start, origin, rule)
                if ok:
                    out_cx[no] = cx
                    out_cy[no] = cy
                    out_r[no] = rr
                    out_i0[no] = start
                    out_i1[no] = e
                    no += 1
            if cut >= 0:
                start = cut
                lo = rs[k]
                for q in range(cut, k + 1):
                    lo = min(lo, rs[q])
                rising = False
    return no


@nb.njit(cache=True)
def _fit_segment(xs, ys, n, origin, rule):
    """Kåsa circle fit of the silhouette points ``xs[:n], ys[:n]`` and the round-object
    tests of :func:`round_discs` (``rule``: a :class:`RoundRule`). Returns ``(ok, cx, cy, r)``."""
    ox, oy = origin
    (band_m, az_step, gap_bins, jump_m, kink_m, min_points, min_radius, max_radius, rms_abs, rms_rel, min_arc, min_sag_rms,
     cut_frac) = rule
    mx = 0.0
    my = 0.0
    for k in range(n):
        mx += xs[k]
        my += ys[k]
    mx /= n
    my /= n
    suu = 0.0
    svv = 0.0
    suv = 0.0
    su3 = 0.0
    sv3 = 0.0
    suvv = 0.0
    svuu = 0.0
    for k in range(n):
        u = xs[k] - mx
        v = ys[k] - my
        suu += u * u
        svv += v * v
        suv += u * v
        su3 += u * u * u
        sv3 += v * v * v
        suvv += u * v * v
        svuu += v * u * u
    det = suu * svv - suv * suv
    if det <= 1e-12 * (suu + svv + 1e-12) ** 2:
        return False, 0.0, 0.0, 0.0  # collinear: a wall face
    b1 = 0.5 * (su3 + suvv)
    b2 = 0.5 * (sv3 + svuu)
    uc = (b1 * svv - b2 * suv) / det
    vc = (suu * b2 - suv * b1) / det
    r = np.sqrt(uc * uc + vc * vc + (suu + svv) / n)
    cx = mx + uc
    cy = my + vc
    if not (r >= min_radius and r <= max_radius):
        return False, cx, cy, r
    # centre beyond the points: a LiDAR sees the near face of a solid
    if np.hypot(cx - ox, cy - oy) <= np.hypot(mx - ox, my - oy):
        return False, cx, cy, r
    ss = 0.0
    a_ref = np.arctan2(my - cy, mx - cx)
    a_lo = 0.0
    a_hi = 0.0
    for k in range(n):
        dx = xs[k] - cx
        dy = ys[k] - cy
        e = np.sqrt(dx * dx + dy * dy) - r
        ss += e * e
        a = np.arctan2(dy, dx) - a_ref
        if a > np.pi:
            a -= 2.0 * np.pi
        elif a < -np.pi:
            a += 2.0 * np.pi
        a_lo = min(a_lo, a)
        a_hi = max(a_hi, a)
    rms = np.sqrt(ss / n)
    if rms > rms_abs + rms_rel * r:
        return False, cx, cy, r
    span = a_hi - a_lo
    if span < min_arc:
        return False, cx, cy, r
    # the arc must bow out of its chord by clearly more than the fit's noise
    if r * (1.0 - np.cos(0.5 * span)) < min_sag_rms * rms:
        return False, cx, cy, r
    return True, cx, cy, r


@nb.njit(cache=True)
def seen_beneath(points, circles, zmin, inner_frac, margin_m):
    """Per disc ``k``, the returns within ``inner_frac·r[k]`` of its centre lying more than
    ``margin_m`` below ``zmin[k]`` (the object's lowest return): ground seen under the
    middle of the disc, which a solid object standing there would hide (a canopy's
    underside has the ground in view beneath it). ``points`` ``(N, 3)``; ``circles = (cx, cy, r)``, each
    ``(K,)`` (m), ``zmin`` ``(K,)`` (m). Returns ``(K,)`` int64 counts."""
    cx, cy, r = circles
    kd = cx.shape[0]
    out = np.zeros(kd, dtype=np.int64)
    if kd == 0:
        return out
    c = 0.5
    x0 = np.inf
    y0 = np.inf
    x1 = -np.inf
    y1 = -np.inf
    for k in range(kd):
        q = inner_frac * r[k]
        x0 = min(x0, cx[k] - q)
        y0 = min(y0, cy[k] - q)
        x1 = max(x1, cx[k] + q)
        y1 = max(y1, cy[k] + q)
    nx = int((x1 - x0) / c) + 1
    ny = int((y1 - y0) / c) + 1
    if nx * ny > 4_000_000:
        c = np.sqrt((x1 - x0 + 1.0) * (y1 - y0 + 1.0) / 4_000_000.0) + 1e-6
        nx = int((x1 - x0) / c) + 1
        ny = int((y1 - y0) / c) + 1
    # disc whose inner part touches each cell (the last one wins where two overlap; rare)
    ids = np.full((nx, ny), -1, dtype=np.int64)
    for k in range(kd):
        q = inner_frac * r[k]
        for i in range(int((cx[k] - q - x0) / c), int((cx[k] + q - x0) / c) + 1):
            for j in range(int((cy[k] - q - y0) / c), int((cy[k] + q - y0) / c) + 1):
                if i >= 0 and i < nx and j >= 0 and j < ny:
                    ids[i, j] = k
    for p in range(points.shape[0]):
        x = points[p, 0]
        y = points[p, 1]
        if x < x0 or x > x1 or y < y0 or y > y1:
            continue
        i = int((x - x0) / c)
        j = int((y - y0) / c)
        if i >= nx or j >= ny:
            continue
        k = ids[i, j]
        if k < 0 or points[p, 2] >= zmin[k] - margin_m:
            continue
        q = inner_frac * r[k]
        if (x - cx[k]) ** 2 + (y - cy[k]) ** 2 <= q * q:
            out[k] += 1
    return out


@nb.njit(cache=True)
def disc_cell_weights(discs, grid, min_fraction, wcell):
    """``wcell[i, j] = max(wcell, weight[k])`` over the cells at least ``min_fraction`` inside
    disc ``k`` (4×4 sub-samples per cell), in place on ``wcell`` ``(nx, ny)``; ``discs``: a
    :class:`~encomp.perception.columns.Discs`, ``grid``: a :class:`~encomp.perception.numeric.CellGrid`.
    Returns the number of cells set."""
    cx, cy, r, weight = discs
    x0, y0, d, nx, ny, snap = grid
    stamped = 0
    for k in range(cx.shape[0]):
        i_lo = max(int(np.floor((cx[k] - r[k] - x0) / d + snap)), 0)
        i_hi = min(int(np.floor((cx[k] + r[k] - x0) / d + snap)), nx - 1)
        j_lo = max(int(np.floor((cy[k] - r[k] - y0) / d + snap)), 0)
        j_hi = min(int(np.floor((cy[k] + r[k] - y0) / d + snap)), ny - 1)
        r2 = r[k] * r[k]
        for ii in range(i_lo, i_hi + 1):
            xs = x0 + (ii - snap) * d
            for jj in range(j_lo, j_hi + 1):
                ys = y0 + (jj - snap) * d
                c = 0
                for p in range(4):
                    dx = xs + (p + 0.5) * 0.25 * d - cx[k]
                    for q in range(4):
                        dy = ys + (q + 0.5) * 0.25 * d - cy[k]
                        if dx * dx + dy * dy <= r2:
                            c += 1
                if c >= min_fraction * 16.0 - 1e-9 and c > 0:
                    if weight[k] > wcell[ii, jj]:
                        if wcell[ii, jj] == 0:
                            stamped += 1
                        wcell[ii, jj] = weight[k]
    return stamped


@nb.njit(cache=True)
def ground_in_cells(scan, skip, band_m, wcell, grid, gcell):
    """``gcell[i, j] +=`` the ground points of the cover band in each cell with ``wcell > 0``,
    except those in ``skip`` (already counted as cover points; empty: none); ``scan``: a
    :class:`~encomp.perception.numeric.ScanPoints` (its points, ``band_h`` and ``is_ground``),
    ``grid``: a :class:`~encomp.perception.numeric.CellGrid`."""
    points, _, band_h, is_ground, _ = scan
    x0, y0, d, nx, ny, snap = grid
    has_skip = skip.shape[0] == points.shape[0]
    idd = exact_recip(d)
    for k in range(points.shape[0]):
        if not is_ground[k] or band_h[k] > band_m or (has_skip and skip[k]):
            continue
        i = int(np.floor(divide(points[k, 0] - x0, d, idd) + snap))
        j = int(np.floor(divide(points[k, 1] - y0, d, idd) + snap))
        if i >= 0 and i < nx and j >= 0 and j < ny and wcell[i, j] > 0:
            gcell[i, j] += 1


@nb.njit(cache=True)
def add_cell_weights(wcell, gcell, cells):
    """Stamp ``wcell`` cover points into the cells (``n_band``, ``n_cover``) and turn the
    ``gcell`` ground points counted there into cover points (unpushed); both are added to
    ``fill_w`` and ``fill_g`` (see ``CellStats.fill_w``); ``cells``: the fused map's
    :class:`~encomp.perception.layers.CellArrays` (in place)."""
    _, n_band, n_cover, _, _, _, _, n_band_ground, _, _, _, _, _, _, fill_w, fill_g = cells
    for i in range(wcell.shape[0]):
        for j in range(wcell.shape[1]):
            w = wcell[i, j]
            if w > 0:
                g = gcell[i, j]
                n_band[i, j] += w
                n_cover[i, j] += w + g
                n_band_ground[i, j] -= g
                fill_w[i, j] += w
                fill_g[i, j] += g
