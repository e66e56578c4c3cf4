"""LiDAR scan matching between keyframes with Open3D ICP, as Pose2 relative-pose factors.

Two things decide how good a keyframe-to-keyframe match is on outdoor scans
(measured on the three scenario route drives, ``encomp loc-eval --scenarios``):

* **Ground returns must go.** The rings a spinning LiDAR draws on the ground move
  with the robot, so every ground point that reaches ICP pulls the match towards
  zero translation. A fixed height cut in the sensor frame (keep ``z > −0.4 m``)
  lets the ground in wherever it rises ahead (hills): on ``mixed`` the matched
  translation read 7.8 % short. :func:`above_local_ground` drops points within
  ``clearance_m`` of the lowest return of their ``cell_m`` column, wherever the
  terrain is (``GROUND_CLEARANCE_M`` of ``GROUND_CELL_M`` columns for the
  keyframes): the bias falls to −0.2 %.
* **Point-to-point ICP is noisy on sparse rings.** Generalized ICP (plane-to-plane,
  Segal et al. 2009) cut the translation error from 3–6 cm to 0.6–2.7 cm RMS per
  1 m keyframe step and the yaw error from 0.08–0.13° to 0.02–0.06°, so the
  keyframes are matched with it (``ICP_METHOD``).

Open3D's point-to-plane and generalized ICP are not bit-reproducible: the same call
on the same clouds returns transforms that differ in the last bits (up to 7.5e-15 m,
20 of 20 keyframe pairs on the forest drive for generalized ICP, 6 of 20 for
point-to-plane; with ``OMP_NUM_THREADS=1`` too). :func:`icp_pose2` rounds their
x, y, yaw to 1e-8 m / rad so the closed loop stays reproducible per seed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from encomp import _validate as V
from encomp.errors import InputError
from encomp.geometry import Pose2, wrap_angle

__all__ = ["IcpResult", "ICP_METHODS", "ScanMatchConfig", "above_local_ground", "icp_pose2", "keyframe_points",
           "match_keyframes"]

#: ``icp_pose2(method=...)``: Open3D's point-to-point, point-to-plane and generalized ICP
ICP_METHODS = ("point_to_point", "point_to_plane", "generalized")
#: m and rad: the grid the point-to-plane and generalized results are rounded to (reproducibility)
_QUANTUM = 1e-8

#: the keyframe matching's ICP: generalized ICP (module doc: the least error on the route drives)
ICP_METHOD = "generalized"
#: :func:`above_local_ground`'s cut for keyframes, m: columns of 2 m hold ground returns on every
#: slope the scenarios have, and 0.3 m above their lowest return drops the ground rings (module doc)
GROUND_CELL_M = 2.0
GROUND_CLEARANCE_M = 0.3
#: voxel size of the downsampling before ICP, m: bounds ICP's cost per keyframe pair
VOXEL_M = 0.4
#: ICP correspondence distance, m: the odometry guess over one keyframe step is off by centimetres,
#: so points farther apart are not the same surface
MAX_CORRESPONDENCE_M = 0.5
#: ICP iterations
MAX_ITER = 30
#: a match with a lower Open3D fitness (share of points paired) has not converged
MIN_FITNESS = 0.6
#: fewer kept points in either keyframe (open ground, nothing above it): no match
MIN_POINTS = 50
#: a match farther than this from the odometry guess is rejected, m and rad: over one keyframe step
#: odometry is not that wrong, so it is a wrong basin, not a correction
MAX_JUMP_M = 2.0
MAX_JUMP_YAW_RAD = 0.2


@dataclass(frozen=True)
class IcpResult:
    """Relative pose of the source keyframe in the target keyframe's frame.

    Attributes:
        delta: ``T_target_source`` as a Pose2 (x, y, yaw; z, roll, pitch dropped).
        fitness: Open3D fitness (share of source points with a correspondence).
        rmse_m: inlier RMSE, m.
        converged: fitness above the caller's threshold.
        accepted: :func:`match_keyframes` only: converged and within its gates of the
            guess (a match to feed the localizer); :func:`icp_pose2` sets it to ``converged``.
    """

    delta: Pose2
    fitness: float
    rmse_m: float
    converged: bool
    accepted: bool = False


@dataclass(frozen=True)
class ScanMatchConfig:
    """Keyframe-to-keyframe LiDAR matching (:func:`keyframe_points`, :func:`match_keyframes`;
    the matching's tuned settings are this module's upper-case constants).

    Attributes:
        range_m: points within this horizontal range of the sensor take part, m (> 0).

    Raises:
        ConfigError: ``range_m`` not > 0.
    """

    range_m: float = 30.0

    def __post_init__(self) -> None:
        V.check_fields(self, range_m=V.positive)


def _check_cloud(name: str, a: np.ndarray, min_points: int) -> None:
    if a.ndim != 2 or a.shape[1] != 3 or len(a) < min_points:
        raise InputError(f"{name} must have shape (N>={min_points}, 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} contains NaN or infinite values")


def above_local_ground(points: np.ndarray, cell_m: float = 2.0, clearance_m: float = 0.3) -> np.ndarray:
    """Mask ``(N,)`` of the points more than ``clearance_m`` above the lowest point of their
    ``cell_m`` × ``cell_m`` column (sensor or world frame, z up): the ground and what lies
    on it lower than ``clearance_m`` are dropped, on slopes as on flat ground.

    A column whose lowest return is on an object (a wall's face seen over its foot's
    occlusion) keeps everything above that object's lowest ``clearance_m``; a column with
    one return drops it. ``points``: ``(N, 3)`` finite, m.
    """
    p = np.asarray(points, dtype=np.float64)
    _check_cloud("points", p, 0)
    if not (np.isfinite(cell_m) and cell_m > 0):
        raise InputError(f"cell_m must be a positive finite size (m), got {cell_m!r}")
    if not (np.isfinite(clearance_m) and clearance_m >= 0):
        raise InputError(f"clearance_m must be a finite height >= 0 (m), got {clearance_m!r}")
    return _above_local_ground(p, cell_m, clearance_m)


def _above_local_ground(p: np.ndarray, cell_m: float, clearance_m: float) -> np.ndarray:
    """:func:`above_local_ground` of checked float64 points ``p``."""
    if not len(p):
        return np.zeros(0, dtype=bool)
    ij = np.floor(p[:, :2] / cell_m).astype(np.int64)
    ij -= ij.min(axis=0)
    key = ij[:, 0] * (int(ij[:, 1].max()) + 1) + ij[:, 1]
    zmin = np.full(int(key.max()) + 1, np.inf)
    np.minimum.at(zmin, key, p[:, 2])
    return p[:, 2] > zmin[key] + clearance_m


def icp_pose2(source_points: np.ndarray, target_points: np.ndarray, init: Pose2 = Pose2(0.0, 0.0, 0.0), *,
              max_correspondence_m: float = 1.0, voxel_m: float = 0.2, max_iter: int = 30,
              min_fitness: float = 0.3, method: str = "point_to_point", normal_radius_m: float = 1.0) -> IcpResult:
    """ICP of two body-frame scans ``(N, 3)``; ``init`` is the odometry guess of ``T_target_source``.

    ``method``: one of :data:`ICP_METHODS`; point-to-plane estimates normals within
    ``normal_radius_m`` (generalized ICP its covariances, Open3D's default 30 neighbours).
    Feed ``result.delta`` to :meth:`Localizer.add_relative_pose(j_target, i_source, ...)`
    when ``result.converged``.
    """
    import open3d as o3d

    if method not in ICP_METHODS:
        raise InputError(f"method must be one of {ICP_METHODS}, got {method!r}")
    src = np.asarray(source_points, dtype=np.float64)
    dst = np.asarray(target_points, dtype=np.float64)
    for name, a in (("source_points", src), ("target_points", dst)):
        _check_cloud(name, a, 3)
    ps, pt = o3d.geometry.PointCloud(), o3d.geometry.PointCloud()
    ps.points = o3d.utility.Vector3dVector(src)
    pt.points = o3d.utility.Vector3dVector(dst)
    if voxel_m > 0:
        ps, pt = ps.voxel_down_sample(voxel_m), pt.voxel_down_sample(voxel_m)
    T0 = np.eye(4)
    c, s = np.cos(init.yaw_rad), np.sin(init.yaw_rad)
    T0[:2, :2] = [[c, -s], [s, c]]
    T0[:2, 3] = [init.x_m, init.y_m]
    reg_ = o3d.pipelines.registration
    criteria = reg_.ICPConvergenceCriteria(max_iteration=max_iter)
    if method == "generalized":
        reg = reg_.registration_generalized_icp(ps, pt, max_correspondence_m, T0,
                                                reg_.TransformationEstimationForGeneralizedICP(), criteria)
    else:
        if method == "point_to_plane":
            for cloud in (ps, pt):
                cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=normal_radius_m, max_nn=20))
            est = reg_.TransformationEstimationPointToPlane()
        else:
            est = reg_.TransformationEstimationPointToPoint()
        reg = reg_.registration_icp(ps, pt, max_correspondence_m, T0, est, criteria)
    T = np.asarray(reg.transformation)
    x, y, yaw = float(T[0, 3]), float(T[1, 3]), float(np.arctan2(T[1, 0], T[0, 0]))
    if method != "point_to_point":
        # Open3D sums these two in parallel in a varying order: identical calls differ in the
        # last bits (measured up to 7.5e-15 m); quantized so the same scans give the same factor
        x, y, yaw = (round(v / _QUANTUM) * _QUANTUM for v in (x, y, yaw))
    ok = bool(reg.fitness >= min_fitness)
    return IcpResult(Pose2(x, y, yaw), float(reg.fitness), float(reg.inlier_rmse), ok, ok)


def keyframe_points(points_sensor: np.ndarray, config: ScanMatchConfig = ScanMatchConfig()) -> np.ndarray:
    """The points of a scan ``(N, 3)`` (sensor frame, m) that take part in matching: within
    ``config.range_m`` horizontally and :func:`above_local_ground`. Returns ``(M, 3)`` float64."""
    ps = np.asarray(points_sensor, dtype=np.float64)
    _check_cloud("points_sensor", ps, 0)
    ps = ps[np.hypot(ps[:, 0], ps[:, 1]) <= config.range_m]
    return ps[_above_local_ground(ps, GROUND_CELL_M, GROUND_CLEARANCE_M)]


def match_keyframes(points: np.ndarray, points_prev: np.ndarray, init: Pose2,
                    config: ScanMatchConfig = ScanMatchConfig()) -> IcpResult:
    """ICP of the current keyframe's :func:`keyframe_points` against the previous one's.

    ``init``: the guess of the current pose in the previous keyframe's frame
    (``T_prev_now``, odometry). The result's ``delta`` is ``T_prev_now``; it is
    ``accepted`` when ICP converged (``MIN_FITNESS``) within ``MAX_JUMP_M`` and
    ``MAX_JUMP_YAW_RAD`` of the guess. Too few points (``MIN_POINTS``): not accepted,
    ``delta = init``, fitness 0. Raises InputError on malformed clouds.
    """
    if len(points) < MIN_POINTS or len(points_prev) < MIN_POINTS:
        return IcpResult(init, 0.0, math.nan, False, False)
    r = icp_pose2(points, points_prev, init, max_correspondence_m=MAX_CORRESPONDENCE_M, voxel_m=VOXEL_M,
                  max_iter=MAX_ITER, min_fitness=MIN_FITNESS, method=ICP_METHOD)
    jump = float(np.hypot(r.delta.x_m - init.x_m, r.delta.y_m - init.y_m))
    ok = r.converged and jump < MAX_JUMP_M and abs(float(wrap_angle(r.delta.yaw_rad - init.yaw_rad))) < MAX_JUMP_YAW_RAD
    return IcpResult(r.delta, r.fitness, r.rmse_m, r.converged, bool(ok))
