"""LiDAR scan matching between keyframes with Open3D ICP, as Pose2 relative-pose factors."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from encomp.errors import InputError
from encomp.geometry import Pose2

__all__ = ["IcpResult", "icp_pose2"]


@dataclass(frozen=True)
class IcpResult:
    """Relative pose of the source keyframe in the target keyframe's frame.

    Attributes:
        delta: ``T_target_source`` as a Pose2 (x, y, yaw; z, roll, pitch dropped).
        fitness: Open3D fitness (share of source points with a correspondence).
        rmse_m: inlier RMSE, m.
        converged: fitness above the caller's threshold.
    """

    delta: Pose2
    fitness: float
    rmse_m: float
    converged: bool


def icp_pose2(source_points: np.ndarray, target_points: np.ndarray, init: Pose2 = Pose2(0.0, 0.0, 0.0), *,
              max_correspondence_m: float = 1.0, voxel_m: float = 0.2, max_iter: int = 30,
              min_fitness: float = 0.3) -> IcpResult:
    """Point-to-point ICP of two body-frame scans ``(N, 3)``; ``init`` is the odometry guess of ``T_target_source``.

    Feed ``result.delta`` to :meth:`Localizer.add_relative_pose(j_target, i_source, ...)`
    when ``result.converged``.
    """
    import open3d as o3d

    src = np.asarray(source_points, dtype=np.float64)
    dst = np.asarray(target_points, dtype=np.float64)
    for name, a in (("source_points", src), ("target_points", dst)):
        if a.ndim != 2 or a.shape[1] != 3 or len(a) < 3:
            raise InputError(f"{name} must have shape (N>=3, 3), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise InputError(f"{name} contains NaN or infinite values")
    ps, pt = o3d.geometry.PointCloud(), o3d.geometry.PointCloud()
    ps.points = o3d.utility.Vector3dVector(src)
    pt.points = o3d.utility.Vector3dVector(dst)
    if voxel_m > 0:
        ps, pt = ps.voxel_down_sample(voxel_m), pt.voxel_down_sample(voxel_m)
    T0 = np.eye(4)
    c, s = np.cos(init.yaw_rad), np.sin(init.yaw_rad)
    T0[:2, :2] = [[c, -s], [s, c]]
    T0[:2, 3] = [init.x_m, init.y_m]
    reg = o3d.pipelines.registration.registration_icp(
        ps, pt, max_correspondence_m, T0,
        o3d.pipelines.registration.TransformationEstimationPointToPoint(),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=max_iter))
    T = np.asarray(reg.transformation)
    yaw = float(np.arctan2(T[1, 0], T[0, 0]))
    return IcpResult(Pose2(T[0, 3], T[1, 3], yaw), float(reg.fitness), float(reg.inlier_rmse),
                     bool(reg.fitness >= min_fitness))
