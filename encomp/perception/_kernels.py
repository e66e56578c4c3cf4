"""numba kernels of the perception stage (per-point binning, voxel union-find)."""
from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def bin_min(ci, cj, z, nx, ny):
    """Per-cell minimum of ``z`` (``inf`` where empty); indices must be in range."""
    out = np.full((nx, ny), np.inf)
    for k in range(z.shape[0]):
        i = ci[k]
        j = cj[k]
        if z[k] < out[i, j]:
            out[i, j] = z[k]
    return out


@nb.njit(cache=True)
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


@nb.njit(cache=True)
def bilinear(surface, x0, y0, c, x, y):
    """Bilinear interpolation of a cell-centred ``surface`` (no NaN) at points ``x, y``."""
    nx, ny = surface.shape
    out = np.empty(x.shape[0])
    for k in range(x.shape[0]):
        u = (x[k] - x0) / c - 0.5
        v = (y[k] - y0) / c - 0.5
        i0 = int(np.floor(u))
        j0 = int(np.floor(v))
        fu = u - i0
        fv = v - j0
        if i0 < 0:
            i0, fu = 0, 0.0
        if j0 < 0:
            j0, fv = 0, 0.0
        i1 = min(i0 + 1, nx - 1)
        j1 = min(j0 + 1, ny - 1)
        if i0 > nx - 1:
            i0, fu = nx - 1, 0.0
        if j0 > ny - 1:
            j0, fv = ny - 1, 0.0
        out[k] = ((1 - fu) * (1 - fv) * surface[i0, j0] + fu * (1 - fv) * surface[i1, j0]
                  + (1 - fu) * fv * surface[i0, j1] + fu * fv * surface[i1, j1])
    return out


@nb.njit(cache=True)
def accumulate(ci, cj, z, hag, is_ground, is_cover, band_m, obst_lo_m, obst_hi_m,
               n_all, n_band, n_cover, zmax, g_sum, g_n, obst_max):
    """Add one scan's points to the per-cell statistics (in place).

    ``n_all``: points per cell; ``n_band``/``n_cover``: points (and cover points)
    at most ``band_m`` above the ground; ``zmax``: max z (``-inf`` empty);
    ``g_sum``/``g_n``: sum and count of ground z; ``obst_max``: max height
    above ground of non-ground points in ``(obst_lo_m, obst_hi_m]`` (``-inf`` none).
    Points with ``ci < 0`` are skipped (outside the grid).
    """
    for k in range(z.shape[0]):
        i = ci[k]
        j = cj[k]
        if i < 0:
            continue
        n_all[i, j] += 1
        if z[k] > zmax[i, j]:
            zmax[i, j] = z[k]
        h = hag[k]
        if h <= band_m:
            n_band[i, j] += 1
            if is_cover[k]:
                n_cover[i, j] += 1
        if is_ground[k]:
            g_sum[i, j] += z[k]
            g_n[i, j] += 1
        elif h > obst_lo_m and h <= obst_hi_m:
            if h > obst_max[i, j]:
                obst_max[i, j] = h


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
