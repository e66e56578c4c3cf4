"""Euclidean cluster extraction and the paper's cover criteria (stage layer)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from encomp.perception._kernels import cluster_reduce, dense_voxel_labels, voxel_components, voxelize

from encomp.perception.config import ClusterConfig, CoverConfig

__all__ = ["Clusters", "cluster_points", "cluster_stats", "ClusterStats", "cover_mask"]

#: Largest dense voxel index (cells) before falling back to the sorted sparse index.
_DENSE_MAX_VOXELS = 8_000_000
#: ``method="dbscan"``: Open3D's neighbourhood radius (m) and core size, on a downsample of half
#: a ``voxel_xy_m`` voxel
_DBSCAN_EPS_M = 0.6
_DBSCAN_MIN_POINTS = 3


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
    """Euclidean clusters of ``points`` ``(N, 3)`` (finite, m); an empty cloud has none."""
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
