"""numba kernels of the perception stage (per-point binning, voxel union-find)."""
from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
def exact_recip(c):
    """``1/c`` when ``c`` is a power of two (then ``v * (1/c)`` equals ``v / c`` bit for bit: both
    are the correctly rounded ``v·2⁻ᵏ``), else 0 (divide)."""
    m, e = math.frexp(c)
    return 1.0 / c if m == 0.5 and e > -500 and e < 500 else 0.0


@nb.njit(cache=True, inline="always")
def _div(v, c, ic):
    # v / c, by the exact reciprocal ic when there is one (a multiplication is several times cheaper)
    return v * ic if ic != 0.0 else v / c


@nb.njit(cache=True)
def bilinear(surface, x0, y0, c, x, y):
    """Bilinear interpolation (linear extrapolation at the rim) of a cell-centred ``surface``
    (no NaN) at points ``x, y``."""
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


@nb.njit(cache=True)
def _find(parent, a):
    root = a
    while parent[root] != root:
        root = parent[root]
    while parent[a] != root:
        nxt = parent[a]
        parent[a] = root
        a = nxt
    return root


@nb.njit(cache=True)
def voxel_components(keys_sorted, vi, vj, vk, ny, nz):
    """Connected components (26-neighbourhood) of occupied voxels.

    Args:
        keys_sorted: ``(V,)`` int64 unique sorted voxel keys ``(i·ny + j)·nz + k``
            with ``j < ny - 1`` and ``k < nz - 1`` (one spare stride so ``+1`` never wraps).
        vi, vj, vk: ``(V,)`` voxel coordinates of those keys (non-negative).
    Returns:
        ``(V,)`` int64 component label per voxel, 0..M-1 in order of first voxel.
    """
    V = keys_sorted.shape[0]
    parent = np.arange(V)
    for a in range(V):
        for di in range(0, 2):
            for dj in range(-1, 2):
                for dk in range(-1, 2):
                    # visit each neighbour pair once: half of the 26-neighbourhood
                    if di == 0 and (dj < 0 or (dj == 0 and dk <= 0)):
                        continue
                    ni = vi[a] + di
                    nj = vj[a] + dj
                    nk = vk[a] + dk
                    if nj < 0 or nk < 0:
                        continue
                    key = (ni * ny + nj) * nz + nk
                    b = np.searchsorted(keys_sorted, key)
                    if b < V and keys_sorted[b] == key:
                        ra = _find(parent, a)
                        rb = _find(parent, b)
                        if ra != rb:
                            if ra < rb:
                                parent[rb] = ra
                            else:
                                parent[ra] = rb
    labels = np.empty(V, dtype=np.int64)
    remap = np.full(V, -1, dtype=np.int64)
    m = 0
    for a in range(V):
        r = _find(parent, a)
        if remap[r] < 0:
            remap[r] = m
            m += 1
        labels[a] = remap[r]
    return labels


@nb.njit(cache=True)
def dense_voxel_labels(vi, vj, vk, nx, ny, nz):
    """Per-point 26-connected voxel component labels using a dense voxel index.

    Args:
        vi, vj, vk: ``(N,)`` non-negative voxel coordinates of each point, below ``nx, ny, nz``.
    Returns:
        ``(N,)`` int64 labels ``0..M-1`` (numbered in order of first point).
    """
    n = vi.shape[0]
    vid = np.full((nx, ny, nz), -1, dtype=np.int32)
    occ_i = np.empty(n, dtype=np.int32)
    occ_j = np.empty(n, dtype=np.int32)
    occ_k = np.empty(n, dtype=np.int32)
    pv = np.empty(n, dtype=np.int64)
    V = 0
    for p in range(n):
        a = vid[vi[p], vj[p], vk[p]]
        if a < 0:
            a = V
            vid[vi[p], vj[p], vk[p]] = a
            occ_i[V] = vi[p]
            occ_j[V] = vj[p]
            occ_k[V] = vk[p]
            V += 1
        pv[p] = a
    parent = np.arange(V)
    for a in range(V):
        i0 = occ_i[a]
        j0 = occ_j[a]
        k0 = occ_k[a]
        for di in range(0, 2):
            ni = i0 + di
            if ni >= nx:
                continue
            for dj in range(-1, 2):
                nj = j0 + dj
                if nj < 0 or nj >= ny:
                    continue
                for dk in range(-1, 2):
                    if di == 0 and (dj < 0 or (dj == 0 and dk <= 0)):
                        continue
                    nk = k0 + dk
                    if nk < 0 or nk >= nz:
                        continue
                    b = vid[ni, nj, nk]
                    if b >= 0:
                        ra = _find(parent, a)
                        rb = _find(parent, b)
                        if ra != rb:
                            if ra < rb:
                                parent[rb] = ra
                            else:
                                parent[ra] = rb
    remap = np.full(V, -1, dtype=np.int64)
    m = 0
    vlab = np.empty(V, dtype=np.int64)
    for a in range(V):
        r = _find(parent, a)
        if remap[r] < 0:
            remap[r] = m
            m += 1
        vlab[a] = remap[r]
    out = np.empty(n, dtype=np.int64)
    for p in range(n):
        out[p] = vlab[pv[p]]
    return out


@nb.njit(cache=True)
def base_layers(n_all, n_band, n_cover, zmax, g_sum, g_n, obst_max, d, k, step_max, tan_slope, inflate,
                n_band_ground, ground_weight, cover_block, block_cover):
    """Height, cover, ground and traversability layers from cell statistics.

    ``k``: slope baseline half-width in cells; ``inflate``: boolean disk stamped
    around blocked cells. See :func:`encomp.perception.layers.traversability`.
    Cover is ``n_cover / (n_band − (1 − ground_weight)·n_band_ground)`` (0 where the
    band holds ground points only and ``ground_weight`` is 0), see
    ``CoverConfig.ground_weight``.
    Cells with cover at least ``cover_block`` are blocked (``> 1`` never); the cover
    tested is ``block_cover`` when it has the grid's shape (NaN: not blocked), else the
    cover layer.
    """
    nx, ny = n_all.shape
    height = np.empty((nx, ny))
    cover = np.empty((nx, ny))
    ground = np.empty((nx, ny))
    trav = np.empty((nx, ny))
    gw1 = 1.0 - ground_weight
    for i in range(nx):
        for j in range(ny):
            # selects, not branches (guarded divisions: the same values as the branches)
            height[i, j] = zmax[i, j] if n_all[i, j] > 0 else np.nan
            nb_ = n_band[i, j]
            den = nb_ - gw1 * n_band_ground[i, j]
            c = n_cover[i, j] / (den if den > 0 else 1.0)
            cover[i, j] = (c if den > 0 else 0.0) if nb_ > 0 else np.nan
            gn = g_n[i, j]
            g = g_sum[i, j] / (gn if gn > 0 else 1)
            g = g if gn > 0 else np.nan
            ground[i, j] = g
            trav[i, j] = 1.0 if not np.isnan(g) else np.nan
    _block_inflate(ground, obst_max, cover, block_cover, step_max, cover_block, d, k, tan_slope, inflate, trav)
    return height, cover, ground, trav


@nb.njit(cache=True)
def _block_inflate(ground, obst_max, cover, block_cover, step_max, cover_block, d, k, tan_slope, inflate, trav):
    """The blocked cells of :func:`base_layers` (body-height obstacle, cover at least
    ``cover_block``, ground slope over ``k`` cells steeper than ``tan_slope``) stamped into
    ``trav`` as 0 with the ``inflate`` disk (in place)."""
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
                s_both = _div(abs(hi - lo), c2, ic2)
                s_lo = _div(abs(g - lo), c1, ic1)
                s_hi = _div(abs(hi - g), c1, ic1)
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
def map_layers(gz, zobs_min, obst_max, top_m, n_all, n_band, n_cover, zmax, n_band_ground, ground_weight, d, k,
               step_max, tan_slope, inflate, cover_block, block_cover, zmin_ng, n_orig, zmax_up):
    """The fused obstacles (``obst_max`` without the cells whose lowest obstacle return
    ``zobs_min`` lies more than ``top_m`` above the fused ground ``gz``), :func:`base_layers`
    on them (ground: ``gz``, NaN unknown) and the ``obstacle``, ``count``, ``underside`` and ``top_unseen`` layers of
    :func:`encomp.perception.layers.build_layers` in one pass over the cells: returns ``height,
    cover, ground, trav, obstacle, count, underside, top_unseen``."""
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
    _block_inflate(ground, obst, cover, block_cover, step_max, cover_block, d, k, tan_slope, inflate, trav)
    return height, cover, ground, trav, obstacle, count, underside, top_unseen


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
def fused_ground_z(g_sum, g_n, g_min, spread, cone, rise_per_cell, dh0):
    """Fused ground per cell (NaN unknown): the mean of the ground points, their lowest
    where they span more than ``spread``; with ``cone``, cells above the slope cone
    (:func:`cone_envelope` with ``rise_per_cell``) by more than ``dh0`` are unknown."""
    nx, ny = g_n.shape
    z = np.full((nx, ny), np.inf)
    for i in range(nx):
        for j in range(ny):
            if g_n[i, j] > 0:
                m = g_sum[i, j] / g_n[i, j]
                z[i, j] = g_min[i, j] if m - g_min[i, j] > spread else m
    ref = cone_envelope(z, rise_per_cell) if cone else z
    for i in range(nx):
        for j in range(ny):
            v = z[i, j]
            z[i, j] = v if (v < np.inf and v - ref[i, j] <= dh0) else np.nan
    return z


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
def finite_rows(a):
    """Boolean mask of the rows of ``(N, 3)`` ``a`` whose three entries are finite."""
    n = a.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for k in range(n):
        out[k] = np.isfinite(a[k, 0]) and np.isfinite(a[k, 1]) and np.isfinite(a[k, 2])
    return out


@nb.njit(cache=True)
def cluster_reduce(points, hag, labels, m):
    """Per-cluster count, bounding box and lowest height above ground (labels ``-1`` skipped)."""
    cnt = np.zeros(m, dtype=np.int64)
    bmin = np.full((m, 3), np.inf)
    bmax = np.full((m, 3), -np.inf)
    base = np.full(m, np.inf)
    for k in range(points.shape[0]):
        l = labels[k]
        if l < 0:
            continue
        cnt[l] += 1
        for d in range(3):
            v = points[k, d]
            if v < bmin[l, d]:
                bmin[l, d] = v
            if v > bmax[l, d]:
                bmax[l, d] = v
        if hag[k] < base[l]:
            base[l] = hag[k]
    return cnt, bmin, bmax, base


@nb.njit(cache=True)
def accumulate_scan(points, hag, band_h, is_ground, is_cover, x0, y0, d, nx, ny, snap, ox, oy, push, band_m,
                    obst_hi_m, n_all, n_band, n_cover, zmax, g_sum, g_n, obst_max, skip_band, n_band_ground,
                    zmin_ng, oz, zmax_up, n_orig, g_min, step_m, zobs_min, zcov_min):
    """One pass: cell of each point (GridSpec rule), cover points pushed ``push`` m
    along the ray from ``(ox, oy)`` for the cover counts (``push = 0``: no push),
    and the per-cell statistics of :class:`~encomp.perception.layers.CellStats`; the cover
    band tests ``band_h``.
    Points with ``skip_band`` set do not enter the cover counts (their object's
    footprint is stamped instead, see :func:`stamp_discs`). ``zmin_ng``: lowest z of
    the non-ground points above the ground (``inf`` none). When ``oz`` (the sensor's
    z) is finite, ``zmax_up`` gets the highest z of the returns above it and
    ``n_orig`` counts the returns (see ``CellStats.zmax_up``). ``g_min``: lowest z of
    the ground points (``inf`` none). ``zobs_min``: lowest z of the points more than
    ``step_m`` and at most ``obst_hi_m`` above the ground (``inf`` none). ``zcov_min``:
    lowest z of the non-ground cover points, in the (pushed) cell they count in
    (``inf`` none). Returns the number of points outside."""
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
        i = int(np.floor(_div(x - x0, d, idd) + snap))
        j = int(np.floor(_div(y - y0, d, idd) + snap))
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
                    bi = int(np.floor(_div(x + push * dx / r - x0, d, idd) + snap))
                    bj = int(np.floor(_div(y + push * dy / r - y0, d, idd) + snap))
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
def bbox3(points):
    """``(lo (3,), hi (3,))`` of ``(N ≥ 1, 3)`` points (numpy's axis-0 reductions are slow here)."""
    lo = points[0].copy()
    hi = points[0].copy()
    for k in range(1, points.shape[0]):
        for d in range(3):
            v = points[k, d]
            if v < lo[d]:
                lo[d] = v
            if v > hi[d]:
                hi[d] = v
    return lo, hi


@nb.njit(cache=True)
def voxelize(points, vx, vy, vz):
    """Voxel coordinates ``(vi, vj, vk)`` from the cloud's lower corner and the grid dims."""
    lo, hi = bbox3(points)
    n = points.shape[0]
    vi = np.empty(n, dtype=np.int64)
    vj = np.empty(n, dtype=np.int64)
    vk = np.empty(n, dtype=np.int64)
    for k in range(n):
        vi[k] = int((points[k, 0] - lo[0]) / vx)
        vj[k] = int((points[k, 1] - lo[1]) / vy)
        vk[k] = int((points[k, 2] - lo[2]) / vz)
    nx = int((hi[0] - lo[0]) / vx) + 1
    ny = int((hi[1] - lo[1]) / vy) + 2
    nz = int((hi[2] - lo[2]) / vz) + 2
    return vi, vj, vk, nx, ny, nz


@nb.njit(cache=True)
def point_cover_band(is_ground, labels_ng, cluster_cover, cluster_zmin, cluster_base, hag, points):
    """Per-point cover flag, cover-band height (see ``ScanResult.band_height_m``) and the
    cluster label of each cover point (``-1`` for the other points).

    ``labels_ng`` labels the non-ground points in their order within the cloud; ``points``
    ``(N, 3)`` (its z is used).
    """
    n = is_ground.shape[0]
    nng = labels_ng.shape[0]
    if nng == 0 or cluster_cover.shape[0] == 0:
        return np.zeros(n, dtype=np.bool_), hag.copy(), np.full(n, -1, dtype=np.int32)
    # every entry is written below
    is_cover = np.empty(n, dtype=np.bool_)
    cover_label = np.empty(n, dtype=np.int32)
    band_h = np.empty(n)
    last = nng - 1
    q = 0
    for k in range(n):
        # selects, not branches: ground and non-ground points come in random order
        g = is_ground[k]
        l = labels_ng[min(q, last)]
        l = -1 if g else l
        q += not g
        lc = max(l, 0)
        cv = (l >= 0) & cluster_cover[lc]
        is_cover[k] = cv
        cover_label[k] = l if cv else -1
        bh = (points[k, 2] - cluster_zmin[lc]) + max(cluster_base[lc], 0.0)
        band_h[k] = bh if cv else hag[k]
    return is_cover, band_h, cover_label


@nb.njit(cache=True)
def sample_prior(x0, y0, c, nx, ny, px0, py0, pd, pnx, pny, snap, g_sum, g_n):
    """Mean ground height of a fused map (``g_sum/g_n``, grid ``px0, py0, pd``) at the
    centres of an ``nx × ny`` grid of ``c`` cells from ``(x0, y0)``; NaN unknown."""
    out = np.full((nx, ny), np.nan)
    ipd = exact_recip(pd)
    # the fused-map column of each column of the grid, once
    pjs = np.empty(ny, dtype=np.int64)
    for j in range(ny):
        y = y0 + (j + 0.5) * c
        pjs[j] = int(np.floor(_div(y - py0, pd, ipd) + snap))
    for i in range(nx):
        x = x0 + (i + 0.5) * c
        pi = int(np.floor(_div(x - px0, pd, ipd) + snap))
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
def circle_fits(x, y, lab, m, ox, oy, max_radius, rms_max, rms_rel, min_points):
    """Algebraic (Kåsa) circle fit of each labelled xy point set, and whether it is a column.

    Accepted (``ok``) when the set has ``min_points``, the radius is at most
    ``max_radius`` with an RMS radial residual of at most ``rms_max + rms_rel·R``,
    and the centre lies beyond the points as seen from the sensor ``(ox, oy)``
    (a return is on the near face of a solid). Returns ``cx, cy, r, n, ok``.
    """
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
def stamp_discs(cx, cy, r, weight, x0, y0, d, nx, ny, snap, min_fraction, n_band, n_cover):
    """Add ``weight[k]`` cover points (numerator and denominator) to each cell whose
    area is at least ``min_fraction`` inside disc ``k`` (4×4 sub-samples per cell;
    the most covered cell when none reaches it). Returns the number of cells stamped."""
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


@nb.njit(cache=True)
def ground_under_cover(points, is_ground, is_cover, band_h, band_m, ox, oy, oz, az_step, reach, min_gap, max_range):
    """Ground returns seen *under* a cover object: mask ``(N,)``.

    Points are binned by azimuth about the sensor ``(ox, oy, oz)`` (``az_step`` rad
    bins: one firing column of a spinning LiDAR). A ground point ``g`` at horizontal
    range ``r_g`` is under cover when a cover point ``c`` of its column (in the cover
    band) lies nearer, ``min_gap ≤ r_g − r_c ≤ reach``, and above the ray to ``g``
    (``z_c`` over the ray's height at ``r_c``): the ray passed beneath the object,
    so ``g`` lies under its overhang (the bulge of a bush), inside its footprint.
    Not flagged when a cover point of that span lies below the ray by more than
    ``min_gap`` (the ray could not have passed: a solid down to the ground, as in
    a cloud that is not one sensor's first returns). A wall's foot has
    ``r_g ≈ r_c`` and is not flagged; ground seen over a low object has the
    object below the ray. Only ground points within ``max_range`` of the sensor
    and within ``reach`` (plus one 1 m cell) of a cover point in xy are tested.
    """
    n = points.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    nb_ = max(1, int(np.round(2.0 * np.pi / az_step)))
    # the cover points of the band and the ground points within range, in cloud order, and
    # the cover points' xy bounds
    mr2 = max_range * max_range
    cidx = np.empty(n, dtype=np.int64)
    gidx = np.empty(n, dtype=np.int64)
    m = 0
    ng = 0
    xlo = np.inf
    ylo = np.inf
    xhi = -np.inf
    yhi = -np.inf
    for k in range(n):
        # branch-free compaction (the flags are in random order to the branch predictor)
        f = is_cover[k] & (band_h[k] <= band_m)
        cidx[m] = k
        m += f
        dx = points[k, 0] - ox
        dy = points[k, 1] - oy
        gidx[ng] = k
        ng += is_ground[k] & (dx * dx + dy * dy <= mr2)
        if f:
            xlo = min(xlo, points[k, 0])
            xhi = max(xhi, points[k, 0])
            ylo = min(ylo, points[k, 1])
            yhi = max(yhi, points[k, 1])
    if m == 0:
        return out
    # coarse 1 m occupancy of the cover points, dilated by the reach
    pad = int(np.ceil(reach)) + 1
    gx0 = np.floor(xlo) - pad
    gy0 = np.floor(ylo) - pad
    gnx = int(xhi - gx0) + pad + 1
    gny = int(yhi - gy0) + pad + 1
    occ = np.zeros((gnx, gny), dtype=np.bool_)
    seed = np.zeros((gnx, gny), dtype=np.bool_)  # cells already dilated (cover points come in clumps)
    ccol = np.empty(m, dtype=np.int64)
    crng = np.empty(m)
    cnt = np.zeros(nb_ + 1, dtype=np.int64)
    rlo = np.full(nb_, np.inf)
    rhi = np.full(nb_, -np.inf)
    for q in range(m):
        k = cidx[q]
        i = int(points[k, 0] - gx0)
        j = int(points[k, 1] - gy0)
        if not seed[i, j]:
            seed[i, j] = True
            for a in range(i - pad + 1, i + pad):
                for b in range(j - pad + 1, j + pad):
                    occ[a, b] = True
        dx = points[k, 0] - ox
        dy = points[k, 1] - oy
        b = _column_d(dx, dy, az_step, nb_)
        ccol[q] = b
        cnt[b + 1] += 1
        rk = np.hypot(dx, dy)
        crng[q] = rk
        rlo[b] = min(rlo[b], rk)
        rhi[b] = max(rhi[b], rk)
    # counting sort by column (stable: cloud order within a column)
    for b in range(nb_):
        cnt[b + 1] += cnt[b]
    idx = np.empty(m, dtype=np.int64)
    cr = np.empty(m)
    fill = cnt[:nb_].copy()
    for q in range(m):
        b = ccol[q]
        idx[fill[b]] = cidx[q]
        cr[fill[b]] = crng[q]
        fill[b] += 1
    for g in range(ng):
        k = gidx[g]
        dx = points[k, 0] - ox
        dy = points[k, 1] - oy
        r2 = dx * dx + dy * dy
        i = int(np.floor(points[k, 0] - gx0))
        j = int(np.floor(points[k, 1] - gy0))
        if i < 0 or i >= gnx or j < 0 or j >= gny or not occ[i, j]:
            continue
        b = _column_d(dx, dy, az_step, nb_)
        if cnt[b + 1] == cnt[b]:
            continue
        # quick reject: no cover point of the column within [rg - reach, rg - min_gap]; first on
        # sqrt(dx² + dy²) (within 1e-14 m of the hypot here) with a 1e-9 m slack, then exactly
        ra = np.sqrt(r2)
        if ra - rlo[b] < min_gap - 1e-9 or ra - rhi[b] > reach + 1e-9:
            continue
        rg = np.hypot(dx, dy)
        if rg <= 1e-9 or rg - rlo[b] < min_gap or rg - rhi[b] > reach:
            continue
        above = False
        below = False
        for q in range(cnt[b], cnt[b + 1]):
            c = idx[q]
            rc = cr[q]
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


#: Bound (rad) on |:func:`_fast_atan2` − float32 atan2| used by :func:`_column_d` (measured max 1.9e-6).
_ATAN_SLACK = 1e-4


@nb.njit(cache=True, inline="always")
def _column_d(dx, dy, az_step, nb_):
    """Firing column ``floor((atan2(dy, dx) + π)/az_step + ½) mod nb_`` of the offset ``(dx, dy) =
    (x − ox, y − oy)`` with atan2 taken in float32 (error ~1e-7 rad against 3.5e-3 rad bins): the
    polynomial atan2 decides where the bin is the same over ±``_ATAN_SLACK`` around it, else (near
    a bin edge, or at the sensor) the float32 atan2 does."""
    if dx * dx + dy * dy > 1e-12:
        a = _fast_atan2(dy, dx)
        lo = int(np.floor((a - _ATAN_SLACK + np.pi) / az_step + 0.5))
        hi = int(np.floor((a + _ATAN_SLACK + np.pi) / az_step + 0.5))
        if lo == hi:
            return lo % nb_
    a = np.float64(np.arctan2(np.float32(dy), np.float32(dx)))
    return int(np.floor((a + np.pi) / az_step + 0.5)) % nb_


@nb.njit(cache=True)
def _fit_segment(xs, ys, n, ox, oy, min_radius, max_radius, rms_abs, rms_rel, min_arc, min_sag_rms):
    """Kåsa circle fit of the silhouette points ``xs[:n], ys[:n]`` and the round-object
    tests of :func:`round_discs`. Returns ``(ok, cx, cy, r)``."""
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
def _split_fit(xs, ys, rs, cut_above, ns, i0, i1, ox, oy, min_points, min_radius, max_radius, rms_abs, rms_rel,
               min_arc, min_sag_rms, kink_m, cut_frac, out_cx, out_cy, out_r, out_i0, out_i1, no):
    """Split the silhouette run ``i0..i1-1`` at its interior range maxima (hysteresis
    ``kink_m``: a convex object's near outline has one range minimum, so a maximum between
    two minima is where two objects meet) and fit each piece (:func:`_fit_segment`) unless
    more than ``cut_frac`` of its bins hold returns of its cluster above the band
    (``cut_above``: the outline may be the band's cut through a taller object, a canopy).
    Appends accepted discs (and their run bounds) to the outputs from index ``no``; returns the new count."""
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
                ok, cx, cy, rr = _fit_segment(xs[start:e], ys[start:e], e - start, ox, oy, min_radius, max_radius,
                                              rms_abs, rms_rel, min_arc, min_sag_rms)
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


@nb.njit(cache=True, inline="always")
def _fast_atan2(y, x):
    """atan2 to ~1e-5 rad (minimax polynomial on one octant; ~5x faster than libm's here)."""
    ax = abs(x)
    ay = abs(y)
    if ax == 0.0 and ay == 0.0:
        return 0.0
    swap = ay > ax
    # selects, not branches (the octant is random to the branch predictor): the same values
    t = (ax if swap else ay) / (ay if swap else ax)
    t2 = t * t
    a = t * (0.99997726 + t2 * (-0.33262347 + t2 * (0.19354346 + t2 * (-0.11643287 + t2 * (0.05265332
                                                                                        - 0.01172120 * t2)))))
    a = 0.5 * np.pi - a if swap else a
    a = np.pi - a if x < 0.0 else a
    return -a if y < 0.0 else a


@nb.njit(cache=True)
def round_discs(points, cover_idx, cover_label, band_h, band_m, exclude, eligible, n_cand, ox, oy, az_step,
                gap_bins, jump_m, kink_m, min_points, min_radius, max_radius, rms_abs, rms_rel, min_arc, min_sag_rms,
                cut_frac):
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
    pieces' bins) and ``label`` (the cluster) of the accepted discs.
    """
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
        a = _fast_atan2(points[k, 1] - oy, points[k, 0] - ox)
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
                    no = _split_fit(xs, ys, rs, ab, ns, seg0, ns, ox, oy, min_points, min_radius, max_radius, rms_abs,
                                    rms_rel, min_arc, min_sag_rms, kink_m, cut_frac, out_cx, out_cy, out_r, out_i0, out_i1, no)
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
def disc_cell_weights(cx, cy, r, weight, x0, y0, d, nx, ny, snap, min_fraction, wcell):
    """``wcell[i, j] = max(wcell, weight[k])`` over the cells at least ``min_fraction`` inside
    disc ``k`` (4×4 sub-samples per cell). Returns the number of cells set."""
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
def ground_in_cells(points, is_ground, skip, band_h, band_m, wcell, x0, y0, d, nx, ny, snap, gcell):
    """``gcell[i, j] +=`` the ground points of the cover band in each cell with ``wcell > 0``,
    except those in ``skip`` (already counted as cover points; empty: none)."""
    has_skip = skip.shape[0] == points.shape[0]
    idd = exact_recip(d)
    for k in range(points.shape[0]):
        if not is_ground[k] or band_h[k] > band_m or (has_skip and skip[k]):
            continue
        i = int(np.floor(_div(points[k, 0] - x0, d, idd) + snap))
        j = int(np.floor(_div(points[k, 1] - y0, d, idd) + snap))
        if i >= 0 and i < nx and j >= 0 and j < ny and wcell[i, j] > 0:
            gcell[i, j] += 1


@nb.njit(cache=True)
def add_cell_weights(wcell, gcell, n_band, n_cover, n_band_ground, fill_w, fill_g):
    """Stamp ``wcell`` cover points into the cells (``n_band``, ``n_cover``) and turn the
    ``gcell`` ground points counted there into cover points (unpushed); both are added to
    ``fill_w`` and ``fill_g`` (see ``CellStats.fill_w``)."""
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


@nb.njit(cache=True)
def seen_beneath(points, cx, cy, r, zmin, inner_frac, margin_m):
    """Per disc ``k``, the returns within ``inner_frac·r[k]`` of its centre lying more than
    ``margin_m`` below ``zmin[k]`` (the object's lowest return): ground seen under the
    middle of the disc, which a solid object standing there would hide (a canopy's
    underside has the ground in view beneath it). Returns ``(K,)`` int64 counts."""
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
def finite_crop_bbox(a, crop, x0, y0, x1, y1, zabs):
    """One pass over ``(N, 3)`` ``a``: the rows to keep (finite, and with ``crop`` inside
    ``[x0, x1] × [y0, y1]`` with ``|z| ≤ zabs``), the number of non-finite rows, the
    number of finite rows cropped, and ``(lo (3,), hi (3,))`` of the kept rows (``inf`` /
    ``-inf`` when none)."""
    n = a.shape[0]
    keep = np.empty(n, dtype=np.bool_)
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    n_bad = 0
    n_crop = 0
    for k in range(n):
        x = a[k, 0]
        y = a[k, 1]
        z = a[k, 2]
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
            keep[k] = False
            n_bad += 1
            continue
        if crop and not (x >= x0 and x <= x1 and y >= y0 and y <= y1 and abs(z) <= zabs):
            keep[k] = False
            n_crop += 1
            continue
        keep[k] = True
        if x < lo[0]:
            lo[0] = x
        if x > hi[0]:
            hi[0] = x
        if y < lo[1]:
            lo[1] = y
        if y > hi[1]:
            hi[1] = y
        if z < lo[2]:
            lo[2] = z
        if z > hi[2]:
            hi[2] = z
    return keep, n_bad, n_crop, lo, hi


@nb.njit(cache=True)
def ground_bins(points, c):
    """The ground grid of ``(N ≥ 1, 3)`` points: origin ``x0 = floor(min x / c)·c`` (same
    for y), the grid size the cell indices ``int((x − x0)/c)`` need and the per-cell minimum and maximum z (``inf`` / ``-inf``
    where empty), in one pass after the bounds."""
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
    return ground_bins_in(points, c, xmin, xmax, ymin, ymax)


@nb.njit(cache=True, inline="always")
def _bilinear1(surface, nx, ny, x0, y0, c, ic, x, y):
    # one point of :func:`bilinear` (the same operations in the same order; ic: exact_recip(c))
    u = _div(x - x0, c, ic) - 0.5
    v = _div(y - y0, c, ic) - 0.5
    i0 = min(max(int(np.floor(u)), 0), max(nx - 2, 0))
    j0 = min(max(int(np.floor(v)), 0), max(ny - 2, 0))
    fu = u - i0 if nx > 1 else 0.0
    fv = v - j0 if ny > 1 else 0.0
    i1 = min(i0 + 1, nx - 1)
    j1 = min(j0 + 1, ny - 1)
    return ((1 - fu) * (1 - fv) * surface[i0, j0] + fu * (1 - fv) * surface[i1, j0]
            + (1 - fu) * fv * surface[i0, j1] + fu * fv * surface[i1, j1])


@nb.njit(cache=True)
def candidate_mean(surface, rise, x0, y0, c, points, keep, tol):
    """Per-cell mean z of the ground candidates, the points within ``tol + rise`` of the
    bilinear ``surface`` in kept cells (NaN where none); the points' cells ``int((x − x0)/c)``
    (``surface`` is on that grid)."""
    nx, ny = surface.shape
    s = np.zeros((nx, ny))
    cnt = np.zeros((nx, ny))
    ic = exact_recip(c)
    for k in range(points.shape[0]):
        i = int(_div(points[k, 0] - x0, c, ic))
        j = int(_div(points[k, 1] - y0, c, ic))
        if not keep[i, j]:
            continue
        g = _bilinear1(surface, nx, ny, x0, y0, c, ic, points[k, 0], points[k, 1])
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
def classify_points(surface, x0, y0, c, points, tol, below):
    """Height above the bilinear ``surface`` and the ground flag (``-below ≤ hag ≤ tol``) of
    ``(N, 3)`` points."""
    nx, ny = surface.shape
    n = points.shape[0]
    hag = np.empty(n)
    isg = np.empty(n, dtype=np.bool_)
    ic = exact_recip(c)
    for k in range(n):
        h = points[k, 2] - _bilinear1(surface, nx, ny, x0, y0, c, ic, points[k, 0], points[k, 1])
        hag[k] = h
        isg[k] = h <= tol and h >= -below
    return hag, isg


@nb.njit(cache=True)
def completion_free_cover(n_band, fill_w, n_cover, fill_g, n_band_ground, ground_weight):
    """Cover density without the round-completion weights (NaN where no band point is
    left; see ``TraversabilityConfig.completion_blocks``)."""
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
def first_surface(zmin, observed, keep, prior_z, has_prior, cone, rise_per_cell, dh0):
    """The cone test and the seed of the first surface of ``segment_ground`` (in place on
    ``keep``): with ``cone``, cells above the slope cone (:func:`cone_envelope` of the observed
    minima, and of ``prior_z`` where finite when ``has_prior``) by more than ``dh0`` are not
    kept. Returns ``(base, valid)``: the kept minima (else the prior where finite), 0 elsewhere,
    and where they are defined."""
    nx, ny = zmin.shape
    if cone:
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
                    gx = _div(surface[1, j] - surface[0, j], c, ic)
                elif i == nx - 1:
                    gx = _div(surface[nx - 1, j] - surface[nx - 2, j], c, ic)
                else:
                    gx = _div(surface[i + 1, j] - surface[i - 1, j], c2, ic2)
            else:
                gx = 0.0
            if ny > 1:
                if j == 0:
                    gy = _div(surface[i, 1] - surface[i, 0], c, ic)
                elif j == ny - 1:
                    gy = _div(surface[i, ny - 1] - surface[i, ny - 2], c, ic)
                else:
                    gy = _div(surface[i, j + 1] - surface[i, j - 1], c2, ic2)
            else:
                gy = 0.0
            h = np.hypot(gx, gy)
            # numpy.minimum: NaN propagates
            out[i, j] = (h if (h <= max_tan or np.isnan(h)) else max_tan) * c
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
def band_cover_xy(is_cover, band_h, band_m, points):
    """Indices (cloud order) of the cover points of the band (``band_h ≤ band_m``) and their
    x and y."""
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
def labelled_mask(n, idx, ok, lab):
    """``(n,)`` bool: True at ``idx[q]`` where ``ok[lab[q]]``."""
    out = np.zeros(n, dtype=np.bool_)
    for q in range(idx.shape[0]):
        if ok[lab[q]]:
            out[idx[q]] = True
    return out


@nb.njit(cache=True)
def classify_split(surface, x0, y0, c, points, tol, below, window, min_h, max_h):
    """:func:`classify_points` and the non-ground split in one call: ``hag, is_ground``, the
    non-ground points and their heights, and (with ``window``) the indices among them with
    ``min_h ≤ hag ≤ max_h`` and those points."""
    nx, ny = surface.shape
    n = points.shape[0]
    hag = np.empty(n)
    isg = np.empty(n, dtype=np.bool_)
    ic = exact_recip(c)
    m = 0
    for k in range(n):
        h = points[k, 2] - _bilinear1(surface, nx, ny, x0, y0, c, ic, points[k, 0], points[k, 1])
        hag[k] = h
        g = (h <= tol) & (h >= -below)
        isg[k] = g
        m += not g
    # branch-free compaction (ground and non-ground come in random order): every point is
    # written at the next slot, which advances for the non-ground ones (one spare slot)
    p_buf = np.empty((m + 1, 3))
    h_buf = np.empty(m + 1)
    inb = np.empty(m + 1 if window else 1, dtype=np.int64)
    q = 0
    kk = 0
    for k in range(n):
        h = hag[k]
        p_buf[q, 0] = points[k, 0]
        p_buf[q, 1] = points[k, 1]
        p_buf[q, 2] = points[k, 2]
        h_buf[q] = h
        ng = not isg[k]
        if window:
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


@nb.njit(cache=True)
def ground_bins_in(points, c, xmin, xmax, ymin, ymax):
    """:func:`ground_bins` with the points' x and y bounds given."""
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
        i = int(_div(points[k, 0] - x0, c, ic))
        j = int(_div(points[k, 1] - y0, c, ic))
        z = points[k, 2]
        # selects, not branches: the order of the points is random to the branch predictor
        a = lo[i, j]
        lo[i, j] = z if z < a else a
        b = hi[i, j]
        hi[i, j] = z if z > b else b
    return x0, y0, nx, ny, lo, hi
