"""Euclidean cluster extraction and the paper's cover criteria (stage layer): clusters of the
non-ground points, their ``h_j, v_j, d_j``, the cover decision per cluster (with the facade
links) and per point. The numba kernels follow the functions they serve."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import NamedTuple

import numba as nb
import numpy as np

from encomp.perception.cloud import bbox3
from encomp.perception.config import ClusterConfig, CoverConfig

__all__ = ["Clusters", "cluster_points", "cluster_stats", "ClusterStats", "cover_mask", "link_facades",
           "ClusterCover"]

#: Largest dense voxel index (cells) before falling back to the sorted sparse index.
_DENSE_MAX_VOXELS = 8_000_000
#: ``method="dbscan"``: Open3D's neighbourhood radius (m) and core size, on a downsample of half
#: a ``voxel_xy_m`` voxel
_DBSCAN_EPS_M = 0.6
_DBSCAN_MIN_POINTS = 3
#: fewest linked facade columns that make cover, and the largest RMS distance (m) of their xy
#: centres from their best line (see ``CoverConfig.facade_link_m``)
_FACADE_MIN_COLUMNS = 3
_FACADE_LINE_RMS_M = 0.1


class ClusterCover(NamedTuple):
    """Per-cluster arrays ``(M,)`` the per-point cover kernel takes: the cover decision, the
    lowest z (world, m) and the lowest point's height above the ground (m)."""

    is_cover: np.ndarray
    zmin: np.ndarray
    base_height: np.ndarray


@dataclass(frozen=True)
class Clusters:
    """Cluster labels of a set of points.

    Attributes:
        labels: ``(N,)`` int64 cluster index ``0..M-1``, ``-1`` for noise.
        n_clusters: ``M``.
    """

    labels: np.ndarray
    n_clusters: int


@dataclass(frozen=True)
class ClusterStats:
    """Per-cluster quantities of the paper (arrays of length ``M``).

    Attributes:
        n_points: ``|C_j|``.
        height_m: ``h_j = max z − min z``, m.
        volume_m3: ``v_j = Δx·Δy·h_j``, m³.
        density_per_m3: ``d_j = |C_j| / v_j`` (``inf`` when ``v_j = 0``), points/m³.
        base_height_m: lowest point's height above the local ground, m.
        bbox_min, bbox_max: ``(M, 3)`` axis-aligned bounds, m.
        is_cover: ``(M,)`` bool, the cover decision of :func:`cover_mask`.
    """

    n_points: np.ndarray
    height_m: np.ndarray
    volume_m3: np.ndarray
    density_per_m3: np.ndarray
    base_height_m: np.ndarray
    bbox_min: np.ndarray
    bbox_max: np.ndarray
    is_cover: np.ndarray


def _voxel_clusters(points: np.ndarray, config: ClusterConfig) -> Clusters:
    n = len(points)
    vi, vj, vk, nxv, ny, nz = voxelize(np.ascontiguousarray(points, dtype=np.float64), config.voxel_xy_m,
                                       config.voxel_xy_m, config.voxel_z_m)
    if nxv * ny * nz <= _DENSE_MAX_VOXELS:
        labels = dense_voxel_labels(vi, vj, vk, nxv, ny, nz)
        return Clusters(labels, int(labels.max()) + 1)
    v = np.column_stack([vi, vj, vk])
    key = (v[:, 0] * ny + v[:, 1]) * nz + v[:, 2]
    keys, inverse = np.unique(key, return_inverse=True)
    vi = keys // (ny * nz)
    rem = keys - vi * (ny * nz)
    vj = rem // nz
    vk = rem - vj * nz
    comp = voxel_components(keys, vi, vj, vk, ny, nz)
    labels = comp[inverse.reshape(n)]
    return Clusters(labels.astype(np.int64), int(comp.max()) + 1 if len(comp) else 0)


def _dbscan_clusters(points: np.ndarray, config: ClusterConfig) -> Clusters:
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    # Downsample first (raw DBSCAN is ~25x slower), then carry labels back per voxel.
    vs = config.voxel_xy_m * 0.5
    lo = points.min(axis=0) - 1e-6
    ds, _, trace = pcd.voxel_down_sample_and_trace(vs, lo, points.max(axis=0) + 1e-6)
    lab_ds = np.asarray(ds.cluster_dbscan(eps=_DBSCAN_EPS_M, min_points=_DBSCAN_MIN_POINTS), dtype=np.int64)
    labels = np.full(len(points), -1, dtype=np.int64)
    for k, idx in enumerate(trace):
        labels[np.asarray(idx)] = lab_ds[k]
    return Clusters(labels, int(lab_ds.max()) + 1 if len(lab_ds) else 0)


def cluster_points(points: np.ndarray, config: ClusterConfig = ClusterConfig()) -> Clusters:
    """Euclidean clusters of ``points`` ``(N, 3)`` (finite, m; see :class:`ClusterConfig`); an empty
    cloud has none."""
    if len(points) == 0:
        return Clusters(np.zeros(0, np.int64), 0)
    if config.method == "voxel":
        return _voxel_clusters(points, config)
    return _dbscan_clusters(points, config)


def cluster_stats(points: np.ndarray, height_above_ground_m: np.ndarray, clusters: Clusters,
                  config: CoverConfig = CoverConfig()) -> ClusterStats:
    """The paper's ``h_j, v_j, d_j`` per cluster and the cover decision.

    Args:
        points: ``(N, 3)`` clustered points, m.
        height_above_ground_m: ``(N,)`` their heights above the local ground, m.
        clusters: labels of ``points``.
    """
    m = clusters.n_clusters
    cnt, bmin, bmax, base = cluster_reduce(np.ascontiguousarray(points, dtype=np.float64),
                                           np.ascontiguousarray(height_above_ground_m, dtype=np.float64),
                                           clusters.labels, m)
    h = bmax[:, 2] - bmin[:, 2]
    vol = (bmax[:, 0] - bmin[:, 0]) * (bmax[:, 1] - bmin[:, 1]) * h
    with np.errstate(divide="ignore", invalid="ignore"):
        dens = np.where(vol > 0, cnt / np.where(vol > 0, vol, 1.0), np.inf)
    is_cover = cover_mask(cnt, h, vol, dens, base, config)
    return ClusterStats(cnt, h, vol, dens, base, bmin, bmax, is_cover)


def cover_mask(n_points, height_m, volume_m3, density_per_m3, base_height_m,
               config: CoverConfig = CoverConfig()) -> np.ndarray:
    """Cover decision per cluster: ``h ≥ h_min ∧ d ≥ d_min ∧ v ≥ v_min`` (paper) plus
    ``|C| ≥ min_points`` and ``base ≤ max_base_height_m`` (see :class:`CoverConfig`)."""
    h = np.asarray(height_m)
    tall = h >= config.h_min_m
    if config.h_top_base_max_m > 0:
        # a cluster standing near the ground whose top clears h_min above it (its foot hidden or
        # taken for ground): see CoverConfig.h_top_base_max_m
        b = np.asarray(base_height_m)
        tall = tall | ((b <= config.h_top_base_max_m) & (b + h >= config.h_min_m))
    return (tall
            & (np.asarray(density_per_m3) >= config.d_min_per_m3)
            & (np.asarray(volume_m3) >= config.v_min_m3)
            & (np.asarray(n_points) >= config.min_points)
            & (np.asarray(base_height_m) <= config.max_base_height_m))


@lru_cache(maxsize=8)
def _plain_height_rule(cv):
    # the config without CoverConfig.h_top_base_max_m (validating a new config per scan costs 0.1 ms)
    return replace(cv, h_top_base_max_m=0.0)


def link_facades(cstats: ClusterStats, cv: CoverConfig) -> ClusterStats:
    """Thin vertical columns of one face seen at a grazing angle, linked into cover (see
    ``CoverConfig.facade_link_m``): ``cstats`` with ``is_cover`` set on the linked columns."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    # the whole cover test but the volume (the plain height rule: columns stand on the ground)
    ok_but_v = cover_mask(cstats.n_points, cstats.height_m, np.full(cstats.n_points.shape, np.inf),
                          cstats.density_per_m3, cstats.base_height_m, _plain_height_rule(cv))
    cand = np.flatnonzero(ok_but_v & ~cstats.is_cover)
    if len(cand) < _FACADE_MIN_COLUMNS:
        return cstats
    c = 0.5 * (cstats.bbox_min[cand, :2] + cstats.bbox_max[cand, :2])
    near = ((c[:, None, :] - c[None, :, :]) ** 2).sum(-1) <= cv.facade_link_m ** 2
    _, roots = connected_components(csr_matrix(near), directed=False)
    cover = cstats.is_cover.copy()
    for r in np.unique(roots):
        g = np.flatnonzero(roots == r)
        if len(g) < _FACADE_MIN_COLUMNS:
            continue
        q = c[g] - c[g].mean(axis=0)
        # smallest principal axis: RMS distance of the column centres from their best line
        ev = np.linalg.eigvalsh(q.T @ q / len(g))
        if math.sqrt(max(float(ev[0]), 0.0)) <= _FACADE_LINE_RMS_M:
            cover[cand[g]] = True
    return replace(cstats, is_cover=cover)


# ---- kernels ------------------------------------------------------------------------------


@nb.njit(cache=True)
def voxelize(points, vx, vy, vz):
    """Voxel coordinates ``(vi, vj, vk)`` ``(N,)`` of ``(N ≥ 1, 3)`` points on a ``vx × vy × vz`` (m)
    grid from the cloud's lower corner, and the grid dims ``nx, ny, nz`` (one spare y and z stride)."""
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
def cluster_reduce(points, hag, labels, m):
    """Per-cluster count ``(m,)``, bounding box ``(m, 3)`` ×2 and lowest height above ground ``(m,)`` of
    ``(N, 3)`` points with ``labels`` ``(N,)`` (``-1`` skipped)."""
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
def point_cover_band(is_ground, labels_ng, clusters, hag, points):
    """Per-point cover flag, cover-band height (see ``ScanResult.band_height_m``) and the
    cluster label of each cover point (``-1`` for the other points), all ``(N,)``.

    ``labels_ng`` labels the non-ground points in their order within the cloud; ``clusters``
    is a :class:`ClusterCover`; ``hag`` ``(N,)`` heights above ground, ``points`` ``(N, 3)`` (its
    z is used).
    """
    cluster_cover, cluster_zmin, cluster_base = clusters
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
