"""The fused / reordered perception kernels equal the plain compositions they replace, bit for
bit. Each reference below is the straightforward formulation (a plain per-point kernel, a
branching version or the numpy expression); inputs are random clouds and grids with NaN/inf
where the kernels see them, cell sizes that are and are not powers of two."""
import math

import numba as nb
import numpy as np
import pytest

from encomp.perception.numeric import CellGrid, ScanPoints, exact_recip, fast_atan2
from encomp.perception.cloud import bbox3, finite_crop_bbox, finite_rows
from encomp.perception.clusters import ClusterCover, point_cover_band
from encomp.perception.ground import (Cone, HeightWindow, Surface, bilinear, candidate_mean, chamfer_fill,
                                      classify_points, classify_split, cone_envelope, fill_where, first_surface,
                                      ground_bins, ground_bins_in, sample_prior, slope_rise)
from encomp.perception.layers import (CellArrays, LayerRule, ScanRule, accumulate_scan, completion_free_cover,
                                      map_layers, stamp_shelter)
from encomp.perception.overhang import UnderCoverRule, firing_column, ground_under_cover


def same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


def cloud(rng, n, span=40.0):
    """Half the points near a gentle ground (z ≈ 0.02·x), the rest up to a few metres above it."""
    p = np.column_stack([rng.uniform(-span, span, n), rng.uniform(-span, span, n), np.zeros(n)])
    up = rng.random(n) < 0.5
    p[:, 2] = 0.02 * p[:, 0] + np.where(up, rng.uniform(0.0, 4.0, n), rng.normal(0.0, 0.05, n))
    return p


# plain per-point kernels (references only)
@nb.njit
def cell_index(x, y, x0, y0, c):
    """Cell indices ``floor((x − x0)/c)`` of points and the grid size they need."""
    n = x.shape[0]
    ci = np.empty(n, dtype=np.int64)
    cj = np.empty(n, dtype=np.int64)
    mi = 0
    mj = 0
    for k in range(n):
        i = int((x[k] - x0) / c)
        j = int((y[k] - y0) / c)
        ci[k] = i
        cj[k] = j
        if i > mi:
            mi = i
        if j > mj:
            mj = j
    return ci, cj, mi + 1, mj + 1


@nb.njit
def bin_min_max(ci, cj, z, nx, ny):
    """Per-cell minimum and maximum of ``z`` (``inf`` / ``-inf`` where empty)."""
    lo = np.full((nx, ny), np.inf)
    hi = np.full((nx, ny), -np.inf)
    for k in range(z.shape[0]):
        i = ci[k]
        j = cj[k]
        if z[k] < lo[i, j]:
            lo[i, j] = z[k]
        if z[k] > hi[i, j]:
            hi[i, j] = z[k]
    return lo, hi


@nb.njit
def bin_mean(ci, cj, z, mask, nx, ny):
    """Per-cell mean of ``z[mask]`` (NaN where no masked point)."""
    s = np.zeros((nx, ny))
    n = np.zeros((nx, ny))
    for k in range(z.shape[0]):
        if mask[k]:
            s[ci[k], cj[k]] += z[k]
            n[ci[k], cj[k]] += 1.0
    out = np.full((nx, ny), np.nan)
    for i in range(nx):
        for j in range(ny):
            if n[i, j] > 0:
                out[i, j] = s[i, j] / n[i, j]
    return out


@nb.njit
def ground_candidates(surface, rise, x0, y0, c, x, y, z, ci, cj, keep, tol):
    """Points within ``tol + rise`` of the first surface, in kept cells."""
    g = bilinear(Surface(surface, x0, y0, c), x, y)
    out = np.empty(x.shape[0], dtype=np.bool_)
    for k in range(x.shape[0]):
        out[k] = keep[ci[k], cj[k]] and (z[k] - g[k]) <= tol + rise[ci[k], cj[k]]
    return out


@nb.njit
def classify(surface, x0, y0, c, x, y, z, tol, below):
    """Height above the surface and the ground flag (``-below ≤ hag ≤ tol``)."""
    g = bilinear(Surface(surface, x0, y0, c), x, y)
    n = x.shape[0]
    hag = np.empty(n)
    isg = np.empty(n, dtype=np.bool_)
    for k in range(n):
        h = z[k] - g[k]
        hag[k] = h
        isg[k] = h <= tol and h >= -below
    return hag, isg


@nb.njit
def fused_obstacles(gz, zobs_min, obst_max, top_m):
    """``obst_max`` with cells whose lowest obstacle return lies more than ``top_m`` above
    the fused ground ``gz`` (finite) dropped (``-inf``); also ``gz`` with NaN as 0 and the
    known-ground indicator, the inputs :func:`_base_layers_ref` takes."""
    nx, ny = gz.shape
    obst = obst_max.copy()
    g0 = np.zeros((nx, ny))
    known = np.zeros((nx, ny), np.int64)
    for i in range(nx):
        for j in range(ny):
            v = gz[i, j]
            if not np.isnan(v):
                g0[i, j] = v
                known[i, j] = 1
                if zobs_min[i, j] < np.inf and zobs_min[i, j] - v > top_m:
                    obst[i, j] = -np.inf
    return obst, g0, known


@nb.njit
def crop_xy(points, x0, y0, x1, y1, zabs):
    """Mask of points inside ``[x0, x1] × [y0, y1]`` with ``|z| ≤ zabs``."""
    n = points.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for k in range(n):
        out[k] = (points[k, 0] >= x0 and points[k, 0] <= x1 and points[k, 1] >= y0 and points[k, 1] <= y1
                  and abs(points[k, 2]) <= zabs)
    return out


@pytest.fixture
def rng():
    return np.random.default_rng(7)


@pytest.mark.parametrize("c", [1.0, 0.5, 0.3, 0.7])
def test_exact_recip_division(c):
    ic = exact_recip(c)
    assert (ic != 0.0) == (c in (1.0, 0.5))
    v = np.random.default_rng(1).normal(0.0, 50.0, 20000)
    if ic:
        assert np.array_equal(v * ic, v / c)
    assert exact_recip(3.0) == 0.0 and exact_recip(0.25) == 4.0 and exact_recip(2.0 ** -600) == 0.0


@pytest.mark.parametrize("c", [1.0, 0.5, 0.3])
def test_ground_bins_equal_cell_index_and_bin_min_max(rng, c):
    p = cloud(rng, 5000)
    x0, y0, nx, ny, lo, hi = ground_bins(p, c)
    x, y, z = (np.ascontiguousarray(p[:, k]) for k in range(3))
    rx0 = math.floor(x.min() / c) * c
    ry0 = math.floor(y.min() / c) * c
    ci, cj, rnx, rny = cell_index(x, y, rx0, ry0, c)
    rlo, rhi = bin_min_max(ci, cj, z, rnx, rny)
    assert (x0, y0, nx, ny) == (rx0, ry0, rnx, rny)
    assert same(lo, rlo) and same(hi, rhi)
    b = ground_bins_in(p, c, (x.min(), x.max(), y.min(), y.max()))
    assert b[:4] == (x0, y0, nx, ny) and same(b[4], lo) and same(b[5], hi)


@pytest.mark.parametrize("c", [1.0, 0.3])
def test_candidate_mean_and_classify_split_equal_the_plain_kernels(rng, c):
    p = cloud(rng, 6000)
    x0, y0, nx, ny, lo, hi = ground_bins(p, c)
    surf = np.where(np.isfinite(lo), lo, 0.0) + rng.normal(0.0, 0.05, lo.shape)
    rise = rng.uniform(0.0, 0.3, lo.shape)
    keep = rng.random(lo.shape) < 0.8
    x, y, z = (np.ascontiguousarray(p[:, k]) for k in range(3))
    ci, cj, _, _ = cell_index(x, y, x0, y0, c)
    cand = ground_candidates(surf, rise, x0, y0, c, x, y, z, ci, cj, keep, 0.1)
    s = Surface(surf, x0, y0, c)
    assert same(candidate_mean(s, rise, p, keep, 0.1), bin_mean(ci, cj, z, cand, nx, ny))
    hag, isg = classify(surf, x0, y0, c, x, y, z, 0.2, 1.0)
    h2, g2, p_ng, h_ng, inb, p_in = classify_split(s, p, 0.2, 1.0, HeightWindow(True, 0.3, 3.0))
    assert same(h2, hag) and same(g2, isg)
    ng = np.flatnonzero(~isg)
    assert same(p_ng, p[ng]) and same(h_ng, hag[ng])
    win = np.flatnonzero((hag[ng] >= 0.3) & (hag[ng] <= 3.0))
    assert same(inb, win) and same(p_in, p[ng][win])
    h3, g3 = classify_points(s, p, 0.2, 1.0)
    assert same(h3, hag) and same(g3, isg)
    _, _, _, _, inb0, p_in0 = classify_split(s, p, 0.2, 1.0, HeightWindow(False, 0.3, 3.0))
    assert inb0.shape == (0,) and p_in0.shape == (0, 3)


def test_finite_crop_bbox_equals_clean_crop_bbox(rng):
    p = cloud(rng, 4000)
    p[::97, 1] = np.nan
    p[::1001, 2] = np.inf
    p[::13, 0] += 60.0
    keep, n_bad, n_crop, lo, hi = finite_crop_bbox(p, True, (-45.0, -45.0, 45.0, 45.0, 3.0))
    fin = finite_rows(p)
    q = p[fin]
    inside = crop_xy(q, -45.0, -45.0, 45.0, 45.0, 3.0)
    assert n_bad == np.count_nonzero(~fin) and n_crop == np.count_nonzero(~inside)
    assert same(p[keep], q[inside])
    rlo, rhi = bbox3(q[inside])
    assert same(lo, rlo) and same(hi, rhi)
    keep2, n_bad2, n_crop2, _, _ = finite_crop_bbox(p, False, (0.0, 0.0, 0.0, 0.0, 0.0))
    assert same(keep2, fin) and n_crop2 == 0 and n_bad2 == n_bad


def test_slope_rise_equals_numpy_gradient(rng):
    for _ in range(60):
        nx, ny = rng.integers(1, 30, 2)
        s = rng.normal(0.0, rng.choice([0.01, 1.0, 100.0]), (nx, ny))
        c = float(rng.choice([1.0, 0.5, 0.3]))
        gx = np.gradient(s, c, axis=0) if nx > 1 else np.zeros_like(s)
        gy = np.gradient(s, c, axis=1) if ny > 1 else np.zeros_like(s)
        assert same(slope_rise(s, c, 0.7), np.minimum(np.hypot(gx, gy), 0.7) * c)


@pytest.mark.parametrize("with_prior", [False, True])
def test_first_surface_equals_numpy_formulation(rng, with_prior):
    zmin = np.where(rng.random((40, 30)) < 0.7, rng.normal(0.0, 1.0, (40, 30)), np.inf)
    observed = np.isfinite(zmin)
    keep0 = observed & (rng.random(zmin.shape) < 0.9)
    prior = np.where(rng.random(zmin.shape) < 0.5, rng.normal(0.0, 1.0, zmin.shape), np.nan)
    keep = keep0.copy()
    base, valid = first_surface(zmin, observed, keep, prior if with_prior else np.zeros((0, 0)),
                                Cone(True, 0.36, 0.3))
    rk = keep0.copy()
    zc = np.where(observed, zmin, np.inf)
    if with_prior:
        zc = np.fmin(zc, np.where(np.isfinite(prior), prior, np.inf))
    rk &= ~(zmin - cone_envelope(zc, 0.36) > 0.3)
    if with_prior:
        use = ~rk & np.isfinite(prior)
        rbase, rvalid = np.where(rk, zmin, np.where(use, prior, 0.0)), rk | use
    else:
        rbase, rvalid = np.where(rk, zmin, 0.0), rk
    assert same(keep, rk) and same(base, rbase) and same(valid, rvalid)
    mean = np.where(rng.random(zmin.shape) < 0.6, rng.normal(0.0, 1.0, zmin.shape), np.nan)
    v = np.isfinite(mean)
    assert same(fill_where(mean, v), chamfer_fill(np.where(v, mean, 0.0), v))


@nb.njit
def _column(x, y, ox, oy, az_step, nb_):
    # the firing column with the float32 atan2 everywhere
    a = np.float64(np.arctan2(np.float32(y - oy), np.float32(x - ox)))
    return int(np.floor((a + np.pi) / az_step + 0.5)) % nb_


@nb.njit
def _columns_match(x, y, ox, oy, az, nb_):
    bad = 0
    for k in range(x.shape[0]):
        if _column(x[k], y[k], ox, oy, az, nb_) != firing_column(x[k] - ox, y[k] - oy, az, nb_):
            bad += 1
    return bad


@pytest.mark.parametrize("az_deg", [0.2, 0.05, 7.3])
def test_firing_column_is_the_float32_column_also_at_bin_edges(rng, az_deg):
    az = math.radians(az_deg)
    nb_ = max(1, int(round(2 * math.pi / az)))
    m = rng.integers(0, nb_ + 1, 200_000)
    # angles on the bin edges, off by 1e-12 .. 1e-5 rad
    a = (m - 0.5) * az - math.pi + rng.normal(0.0, 1e-6, len(m)) * rng.choice([1e-6, 1e-3, 1.0, 10.0], len(m))
    r = rng.uniform(0.01, 60.0, len(m)) * rng.choice([1e-4, 1.0, 100.0], len(m))
    ox, oy = 3.7, -12.1
    assert _columns_match(ox + r * np.cos(a), oy + r * np.sin(a), ox, oy, az, nb_) == 0
    assert _columns_match(rng.normal(0, 30, 50_000), rng.normal(0, 30, 50_000), 0.0, 0.0, az, nb_) == 0
    assert _columns_match(ox + rng.normal(0, 1e-6, 20_000), oy + rng.normal(0, 1e-6, 20_000), ox, oy, az, nb_) == 0


def _ground_under_cover_ref(points, is_ground, is_cover, band_h, band_m, ox, oy, oz, az_step, reach, min_gap,
                            max_range):
    # the documented rule, written plainly (per ground point, over all cover band points of its column)
    nb_ = max(1, int(np.round(2.0 * np.pi / az_step)))
    col = lambda x, y: _column(x, y, ox, oy, az_step, nb_)  # noqa: E731
    cov = np.flatnonzero(is_cover & (band_h <= band_m))
    out = np.zeros(len(points), bool)
    if not len(cov):
        return out
    ccol = np.array([col(points[k, 0], points[k, 1]) for k in cov])
    cr = np.hypot(points[cov, 0] - ox, points[cov, 1] - oy)
    xlo, ylo = points[cov, 0].min(), points[cov, 1].min()
    pad = int(np.ceil(reach)) + 1
    gx0, gy0 = np.floor(xlo) - pad, np.floor(ylo) - pad
    cells = {(int(points[k, 0] - gx0) + a, int(points[k, 1] - gy0) + b) for k in cov
             for a in range(-pad + 1, pad) for b in range(-pad + 1, pad)}
    for k in np.flatnonzero(is_ground):
        dx, dy = points[k, 0] - ox, points[k, 1] - oy
        if dx * dx + dy * dy > max_range * max_range:
            continue
        if (int(np.floor(points[k, 0] - gx0)), int(np.floor(points[k, 1] - gy0))) not in cells:
            continue
        rg = np.hypot(dx, dy)
        sel = ccol == col(points[k, 0], points[k, 1])
        if rg <= 1e-9 or not sel.any():
            continue
        above = below = False
        for c, rc in zip(cov[sel], cr[sel]):
            gap = rg - rc
            if gap < min_gap or gap > reach:
                continue
            ray = oz + (points[k, 2] - oz) * (rc / rg)
            if points[c, 2] > ray:
                above = True
            elif points[c, 2] < ray - min_gap:
                below = True
                break
        out[k] = above and not below
    return out


def test_ground_under_cover_equals_the_plain_rule(rng):
    n = 3000
    ang = rng.uniform(-np.pi, np.pi, n)
    r = rng.uniform(1.0, 35.0, n)
    p = np.column_stack([r * np.cos(ang), r * np.sin(ang), rng.uniform(-0.2, 2.5, n)])
    # cover points clustered on a few bushes so that columns hold both kinds
    bush = rng.random(n) < 0.35
    centres = rng.uniform(-15, 15, (6, 2))
    which = rng.integers(0, 6, n)
    p[bush, :2] = centres[which[bush]] + rng.normal(0.0, 0.6, (bush.sum(), 2))
    p[bush, 2] = rng.uniform(0.1, 1.8, bush.sum())
    ground = ~bush & (p[:, 2] < 0.3)
    cover = bush
    band_h = np.where(bush, p[:, 2], p[:, 2])
    args = (p, ground, cover, band_h, 2.0, 0.4, -0.3, 0.8, math.radians(0.8), 0.8, 0.1, 30.0)
    got = ground_under_cover(ScanPoints(p, band_h, band_h, ground, cover), (0.4, -0.3, 0.8),
                             UnderCoverRule(2.0, math.radians(0.8), 0.8, 0.1, 30.0))
    ref = _ground_under_cover_ref(*args)
    assert got.any() and same(got, ref)


def test_point_cover_band_equals_numpy_formulation(rng):
    n = 5000
    isg = rng.random(n) < 0.6
    m = 40
    labels = np.where(rng.random(np.count_nonzero(~isg)) < 0.2, -1, rng.integers(0, m, np.count_nonzero(~isg)))
    ccov = rng.random(m) < 0.5
    zmin = rng.normal(0.0, 1.0, m)
    base = rng.normal(0.0, 0.3, m)
    hag = rng.normal(0.5, 1.0, n)
    p = cloud(rng, n)
    is_cover, band_h, lab = point_cover_band(isg, labels, ClusterCover(ccov, zmin, base), hag, p)
    ng = np.flatnonzero(~isg)
    rc = np.zeros(n, bool)
    rl = np.full(n, -1, np.int32)
    rb = hag.copy()
    ok = (labels >= 0) & ccov[np.maximum(labels, 0)]
    rc[ng[ok]] = True
    rl[ng[ok]] = labels[ok]
    rb[ng[ok]] = (p[ng[ok], 2] - zmin[labels[ok]]) + np.maximum(base[labels[ok]], 0.0)
    assert same(is_cover, rc) and same(lab, rl) and same(band_h, rb)
    e = point_cover_band(isg, np.zeros(0, np.int64), ClusterCover(ccov, zmin, base), hag, p)
    assert not e[0].any() and same(e[1], hag)


@nb.njit
def _base_layers_ref(n_all, n_band, n_cover, zmax, g_sum, g_n, obst_max, d, k, step_max, tan_slope, inflate,
                     n_band_ground, ground_weight, cover_block, block_cover):
    # the height, cover, ground and traversability layers written plainly (branches, divisions)
    nx, ny = n_all.shape
    height = np.full((nx, ny), np.nan)
    cover = np.full((nx, ny), np.nan)
    ground = np.full((nx, ny), np.nan)
    for i in range(nx):
        for j in range(ny):
            if n_all[i, j] > 0:
                height[i, j] = zmax[i, j]
            if n_band[i, j] > 0:
                den = n_band[i, j] - (1.0 - ground_weight) * n_band_ground[i, j]
                cover[i, j] = n_cover[i, j] / den if den > 0 else 0.0
            if g_n[i, j] > 0:
                ground[i, j] = g_sum[i, j] / g_n[i, j]
    blocked = np.zeros((nx, ny), dtype=np.bool_)
    own = block_cover.shape[0] == nx and block_cover.shape[1] == ny
    for i in range(nx):
        for j in range(ny):
            cb = block_cover[i, j] if own else cover[i, j]
            if obst_max[i, j] > step_max or cb >= cover_block:
                blocked[i, j] = True
                continue
            g = ground[i, j]
            if np.isnan(g):
                continue
            s2 = 0.0
            for axis in range(2):
                if axis == 0:
                    lo = ground[i - k, j] if i - k >= 0 else np.nan
                    hi = ground[i + k, j] if i + k < nx else np.nan
                else:
                    lo = ground[i, j - k] if j - k >= 0 else np.nan
                    hi = ground[i, j + k] if j + k < ny else np.nan
                if not np.isnan(lo) and not np.isnan(hi):
                    s = abs(hi - lo) / (2 * k * d)
                elif not np.isnan(lo):
                    s = abs(g - lo) / (k * d)
                elif not np.isnan(hi):
                    s = abs(hi - g) / (k * d)
                else:
                    s = 0.0
                s2 += s * s
            if s2 > tan_slope * tan_slope:
                blocked[i, j] = True
    trav = np.full((nx, ny), np.nan)
    for i in range(nx):
        for j in range(ny):
            if not np.isnan(ground[i, j]):
                trav[i, j] = 1.0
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
    return height, cover, ground, trav


def test_stamp_shelter_and_completion_free_cover(rng):
    s = (60, 50)
    cover = np.where(rng.random(s) < 0.5, rng.random(s), np.nan)
    n_all = rng.integers(0, 3, s)
    out = stamp_shelter(cover, n_all, 0.5, 4.0)
    ref = np.zeros(s)
    for i, j in zip(*np.nonzero(cover >= 0.5)):
        for a in range(-4, 5):
            for b in range(-4, 5):
                ii, jj = i + a, j + b
                dist = np.sqrt(a * a + b * b)
                if 0 <= ii < s[0] and 0 <= jj < s[1] and not dist > 4.0:
                    ref[ii, jj] = max(ref[ii, jj], cover[i, j] * (1.0 - dist / 4.0))
    ref[(n_all == 0) & (ref <= 0)] = np.nan
    assert same(out, ref)
    n_band = rng.integers(0, 8, s)
    fill_w = np.minimum(n_band, rng.integers(0, 3, s))
    fill_g = rng.integers(0, 2, s)
    n_cover = np.minimum(n_band, rng.integers(0, 8, s)) + fill_w + fill_g
    n_bg = rng.integers(0, 3, s)
    nb_, nc_ = n_band - fill_w, n_cover - fill_w - fill_g
    den = nb_ - (1.0 - 0.3) * (n_bg + fill_g)
    with np.errstate(divide="ignore", invalid="ignore"):
        ref = np.where(nb_ > 0, np.where(den > 0, nc_ / np.where(den > 0, den, 1.0), 0.0), np.nan)
    z = np.zeros(s, np.int64)
    cells = CellArrays(z, n_band, n_cover, z, z, z, z, n_bg, z, z, z, z, z, z, fill_w, fill_g)
    assert same(completion_free_cover(cells, 0.3), ref)


@nb.njit
def _fast_atan2_branching(y, x):
    # fast_atan2 with branches instead of selects
    ax = abs(x)
    ay = abs(y)
    if ax == 0.0 and ay == 0.0:
        return 0.0
    swap = ay > ax
    t = ax / ay if swap else ay / ax
    t2 = t * t
    a = t * (0.99997726 + t2 * (-0.33262347 + t2 * (0.19354346 + t2 * (-0.11643287 + t2 * (0.05265332
                                                                                        - 0.01172120 * t2)))))
    if swap:
        a = 0.5 * np.pi - a
    if x < 0.0:
        a = np.pi - a
    return -a if y < 0.0 else a


@nb.njit
def _atan2_pair(x, y):
    a = np.empty(x.shape[0])
    b = np.empty(x.shape[0])
    for k in range(x.shape[0]):
        a[k] = fast_atan2(y[k], x[k])
        b[k] = _fast_atan2_branching(y[k], x[k])
    return a, b


def test_fast_atan2_selects_equal_the_branches(rng):
    x = rng.normal(0.0, 10.0, 200_000)
    y = rng.normal(0.0, 10.0, 200_000)
    x[:100] = 0.0
    y[50:150] = 0.0
    x[200:300] = y[200:300]
    x[300:400] = -y[300:400]
    x[400:450] = -0.0
    a, b = _atan2_pair(x, y)
    assert np.array_equal(a.view(np.int64), b.view(np.int64))


@nb.njit
def _accumulate_ref(points, hag, band_h, is_ground, is_cover, x0, y0, d, nx, ny, snap, ox, oy, push, band_m,
                    obst_hi_m, n_all, n_band, n_cover, zmax, g_sum, g_n, obst_max, skip_band, n_band_ground,
                    zmin_ng, oz, zmax_up, n_orig, g_min, step_m, zobs_min, zcov_min):
    # every statistic updated per point
    n_out = 0
    has_oz = np.isfinite(oz)
    for k in range(points.shape[0]):
        x = points[k, 0]
        y = points[k, 1]
        z = points[k, 2]
        i = int(np.floor((x - x0) / d + snap))
        j = int(np.floor((y - y0) / d + snap))
        inside = i >= 0 and i < nx and j >= 0 and j < ny
        h = hag[k]
        if inside:
            n_all[i, j] += 1
            if z > zmax[i, j]:
                zmax[i, j] = z
            if has_oz:
                n_orig[i, j] += 1
                if z > oz and z > zmax_up[i, j]:
                    zmax_up[i, j] = z
            if is_ground[k]:
                g_sum[i, j] += z
                g_n[i, j] += 1
                if z < g_min[i, j]:
                    g_min[i, j] = z
            elif h > 0.0:
                if z < zmin_ng[i, j]:
                    zmin_ng[i, j] = z
                if h <= obst_hi_m:
                    if h > obst_max[i, j]:
                        obst_max[i, j] = h
                    if h > step_m and z < zobs_min[i, j]:
                        zobs_min[i, j] = z
        else:
            n_out += 1
        if band_h[k] <= band_m and not skip_band[k]:
            bi = i
            bj = j
            if is_cover[k] and push > 0.0:
                dx = x - ox
                dy = y - oy
                r = np.sqrt(dx * dx + dy * dy)
                if r > 1e-9:
                    bi = int(np.floor((x + push * dx / r - x0) / d + snap))
                    bj = int(np.floor((y + push * dy / r - y0) / d + snap))
            if bi >= 0 and bi < nx and bj >= 0 and bj < ny:
                n_band[bi, bj] += 1
                if is_cover[k]:
                    n_cover[bi, bj] += 1
                    if not is_ground[k] and z < zcov_min[bi, bj]:
                        zcov_min[bi, bj] = z
                elif is_ground[k]:
                    n_band_ground[bi, bj] += 1
    return n_out


@pytest.mark.parametrize("d,oz,push", [(0.5, 0.8, 0.15), (0.3, np.nan, 0.15), (0.5, 0.8, 0.0)])
def test_accumulate_scan_equals_the_plain_pass(rng, d, oz, push):
    n = 20000
    p = cloud(rng, n, span=22.0)  # some points off the 40 x 40 grid
    isg = rng.random(n) < 0.6
    cover = ~isg & (rng.random(n) < 0.5)
    cover |= isg & (rng.random(n) < 0.05)  # ground seen under cover counts as cover
    hag = np.where(isg, rng.normal(0.0, 0.1, n), rng.uniform(-0.5, 4.0, n))
    band_h = np.where(rng.random(n) < 0.1, 3.0, hag)
    skip = cover & (rng.random(n) < 0.1)
    skip |= isg & (rng.random(n) < 0.02)
    g = (-10.0, -10.0, d, 40, 40, 1e-9, 1.0, -2.0, push, 2.0, 0.8)

    def stats():
        s = (40, 40)
        r = np.random.default_rng(3)
        # a fused map with earlier scans in it
        return [r.integers(0, 3, s), r.integers(0, 3, s), r.integers(0, 2, s), r.normal(0, 1, s), r.normal(0, 1, s),
                r.integers(0, 3, s), np.full(s, -np.inf), r.integers(0, 2, s), np.full(s, np.inf),
                np.full(s, -np.inf), r.integers(0, 3, s), np.full(s, np.inf), np.full(s, np.inf), np.full(s, np.inf)]

    def run(f):
        a = stats()
        n_all, n_band, n_cover, zmax, g_sum, g_n, obst_max, n_bg, zmin_ng, zmax_up, n_orig, g_min, zobs, zcov = a
        if f is accumulate_scan:
            cells = CellArrays(n_all, n_band, n_cover, zmax, g_sum, g_n, obst_max, n_bg, zmin_ng, zmax_up, n_orig,
                               g_min, zobs, zcov, np.zeros((40, 40), np.int64), np.zeros((40, 40), np.int64))
            out = f(ScanPoints(p, hag, band_h, isg, cover), skip, CellGrid(*g[:6]), ScanRule(*g[6:8], oz, *g[8:], 0.2),
                    cells)
        else:
            out = f(p, hag, band_h, isg, cover, *g, n_all, n_band, n_cover, zmax, g_sum, g_n, obst_max, skip, n_bg,
                    zmin_ng, oz, zmax_up, n_orig, g_min, 0.2, zobs, zcov)
        return out, a

    o1, a1 = run(accumulate_scan)
    o2, a2 = run(_accumulate_ref)
    assert o1 == o2 and o1 > 0
    for x, y in zip(a1, a2):
        assert same(x, y)


@pytest.mark.parametrize("own,top,d,k", [(False, 0.8, 0.5, 1), (True, 0.8, 0.5, 1), (False, np.inf, 0.5, 1),
                                         (True, 0.8, 0.3, 2)])
def test_map_layers_equal_fused_obstacles_plain_layers_and_the_numpy_layers(rng, own, top, d, k):
    s = (45, 35)
    gz = np.where(rng.random(s) < 0.7, np.cumsum(rng.normal(0.0, 0.2, s), axis=1), np.nan)
    zobs = np.where(rng.random(s) < 0.2, gz + rng.uniform(0.0, 2.0, s), np.inf)
    zobs[np.isnan(zobs)] = 1.0
    obst_max = np.where(rng.random(s) < 0.2, rng.uniform(0.0, 0.8, s), -np.inf)
    n_all = rng.integers(0, 4, s)
    n_band = rng.integers(0, 6, s)
    n_cover = np.minimum(n_band, rng.integers(0, 4, s))
    n_bg = np.minimum(n_band - n_cover, rng.integers(0, 3, s))
    zmax = rng.normal(0.0, 2.0, s)
    zmin_ng = np.where(rng.random(s) < 0.3, rng.normal(0.0, 1.0, s), np.inf)
    n_orig = rng.integers(0, 2, s)
    zmax_up = np.where(rng.random(s) < 0.5, rng.normal(0.0, 1.0, s), -np.inf)
    bc = np.where(rng.random(s) < 0.5, rng.random(s), np.nan) if own else np.zeros((0, 0))
    infl = np.ones((3, 3), bool)
    infl = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], bool) if k == 2 else infl
    z = np.zeros(s, np.int64)
    cells = CellArrays(n_all, n_band, n_cover, zmax, z, z, obst_max, n_bg, zmin_ng, zmax_up, n_orig, z, zobs, z, z, z)
    got = map_layers(cells, gz, bc, LayerRule(top, 0.3, d, k, 0.2, 0.45, infl, 0.5))
    obst, g0, known = fused_obstacles(gz, zobs, obst_max, top)
    ref = _base_layers_ref(n_all, n_band, n_cover, zmax, g0, known, obst, d, k, 0.2, 0.45, infl, n_bg, 0.3, 0.5, bc)
    # the other layers as numpy expressions
    ref = ref + (np.where(np.isfinite(obst), obst, np.where(n_all > 0, 0.0, np.nan)), n_all.astype(np.float64),
                 np.where(np.isfinite(zmin_ng), zmin_ng, np.nan),
                 np.where(n_orig > 0, (zmax_up >= zmax).astype(np.float64), np.nan))
    assert len(got) == len(ref) == 8
    for a, b in zip(got, ref):
        assert same(a, b)


def test_sample_prior_equals_the_per_cell_lookup(rng):
    g_n = rng.integers(0, 3, (30, 25))
    g_sum = rng.normal(0.0, 1.0, g_n.shape) * g_n
    for c, pd in ((1.0, 0.5), (0.7, 0.3)):
        x0, y0 = -3.3, 1.9
        out = sample_prior(CellGrid(x0, y0, c, 14, 11, 0.0), CellGrid(-4.0, 0.5, pd, 30, 25, 1e-9), g_sum, g_n)
        ref = np.full((14, 11), np.nan)
        for i in range(14):
            for j in range(11):
                pi = int(np.floor((x0 + (i + 0.5) * c - -4.0) / pd + 1e-9))
                pj = int(np.floor((y0 + (j + 0.5) * c - 0.5) / pd + 1e-9))
                if 0 <= pi < 30 and 0 <= pj < 25 and g_n[pi, pj] > 0:
                    ref[i, j] = g_sum[pi, pj] / g_n[pi, pj]
        assert same(out, ref) and np.isfinite(out).any()
