"""Spinning LiDAR model of the Velodyne VLP-32C (simulator layer)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import open3d as o3d

from encomp import _validate as V
from encomp.geometry import Pose2
from encomp.types import LidarScan

__all__ = ["LidarConfig", "Lidar", "LidarScan", "VLP32C_ELEVATIONS_DEG"]

#: The VLP-32C's 32 beam elevations (deg): dense near the horizon, -25° .. +15°.
VLP32C_ELEVATIONS_DEG = (
    -25.0, -15.639, -11.31, -8.843, -7.254, -6.148, -5.333, -4.667, -4.0, -3.667, -3.333, -3.0,
    -2.667, -2.333, -2.0, -1.667, -1.333, -1.0, -0.667, -0.333, 0.0, 0.333, 0.667, 1.0,
    1.333, 1.667, 2.333, 3.333, 4.667, 7.0, 10.333, 15.0,
)


@dataclass(frozen=True)
class LidarConfig:
    """VLP-32C-like spinning LiDAR.

    Attributes:
        elevations_deg: beam elevations (32 for the VLP-32C).
        n_azimuth: azimuth steps per revolution (1800 → 0.2°, 57,600 rays).
        max_range_m: returns beyond are dropped (VLP-32C: 200 m spec; 100 m default here).
        min_range_m: returns closer are dropped (the robot's own body).
        range_noise_m: 1-σ Gaussian range noise (VLP-32C: ±3 cm typical).
        dropout_prob: probability that a return is lost.
        mount_height_m: sensor height above the ground under the robot.
    """

    elevations_deg: tuple[float, ...] = VLP32C_ELEVATIONS_DEG
    n_azimuth: int = 1800
    max_range_m: float = 100.0
    min_range_m: float = 0.5
    range_noise_m: float = 0.02
    dropout_prob: float = 0.02
    mount_height_m: float = 0.6

    def __post_init__(self) -> None:
        V.check_fields(self, n_azimuth=V.positive_int, max_range_m=V.positive, min_range_m=V.non_negative,
                       range_noise_m=V.non_negative, dropout_prob=(V.in_range, 0.0, 1.0), mount_height_m=V.positive)
        if not self.elevations_deg:
            raise V.ConfigError("LidarConfig.elevations_deg must not be empty")
        if self.min_range_m >= self.max_range_m:
            raise V.ConfigError(f"LidarConfig.min_range_m must be < max_range_m, got {self.min_range_m}")

    @property
    def n_rays(self) -> int:
        return len(self.elevations_deg) * self.n_azimuth


class Lidar:
    """Ray-casts a :class:`LidarConfig` against a :class:`~encomp.sim.world.World`.

    The sensor is modelled level (no roll/pitch from the terrain): a gimbal-like
    simplification; points are still correct 3-D returns of the true geometry.
    """

    def __init__(self, config: LidarConfig | None = None):
        self.config = config or LidarConfig()
        el = np.radians(np.asarray(self.config.elevations_deg))
        az = np.arange(self.config.n_azimuth) * (2 * math.pi / self.config.n_azimuth)
        E, A = np.meshgrid(el, az, indexing="ij")
        self._dirs_sensor = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1).reshape(-1, 3)
        self._ring = np.repeat(np.arange(len(el)), len(az)).astype(np.int16)

    def scan(self, world, pose: Pose2, rng: np.random.Generator, t_s: float = 0.0) -> LidarScan:
        """Simulate one revolution at robot ``pose`` (the sensor sits on the terrain + mount height)."""
        cfg = self.config
        z0 = float(world.terrain_height(np.array([pose.x_m, pose.y_m]))) + cfg.mount_height_m
        origin = np.array([pose.x_m, pose.y_m, z0])
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        ds = self._dirs_sensor
        dw = np.empty_like(ds)
        dw[:, 0] = c * ds[:, 0] - s * ds[:, 1]
        dw[:, 1] = s * ds[:, 0] + c * ds[:, 1]
        dw[:, 2] = ds[:, 2]
        rays = np.empty((len(ds), 6), dtype=np.float32)
        rays[:, :3] = origin
        rays[:, 3:] = dw
        t = world.scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        keep = (t >= cfg.min_range_m) & (t <= cfg.max_range_m)
        if cfg.dropout_prob > 0:
            keep &= rng.random(len(t)) >= cfg.dropout_prob
        r = t[keep].astype(np.float64)
        if cfg.range_noise_m > 0:
            r = r + rng.normal(0.0, cfg.range_noise_m, len(r))
        p_s = (ds[keep] * r[:, None]).astype(np.float32)
        p_w = (origin[None] + dw[keep] * r[:, None]).astype(np.float32)
        return LidarScan(points_sensor=p_s, points_world=p_w, origin_world=origin, pose=pose,
                         ring=self._ring[keep], t_s=t_s)
