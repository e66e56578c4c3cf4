"""Maps from LiDAR returns for dataset building when the perception/ATAVE stages are absent (layer 3).

:class:`MapBuilder` fuses scans (sensor-frame points placed with the *estimated*
pose) into a dense column-count grid (cells × height bins) and derives world
layers: ``height`` (max z per cell; NaN unobserved), ``cover`` (the paper's
``c_ij = |P^c_ij| / |P_ij|`` with ``P^c`` the returns more than ``cover_min_m``
above the local ground: a stand-in for cluster-based cover objects),
``shelter`` (cover spread over ``shelter_radius_m``) and ``tau`` (line of sight
over the fused height map from each threat present, eye ``eye_height_m`` above
the ground, within ``range_m``; belief 1), evaluated in a window around the robot.
Scans are registered vertically on the fused ground under the robot (the robot
knows no absolute altitude). Uses only what the robot measured, never the
simulator's ground truth.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from encomp.geometry import Pose2
from encomp.grid import GridSpec
from encomp.maps import MultiMap

__all__ = ["MapBuilder", "visibility_window"]


def visibility_window(height_rel: np.ndarray, grid: GridSpec, observer_xy, eye_m: float, range_m: float,
                      ij0: tuple[int, int], ij1: tuple[int, int], target_m: float = 0.5,
                      n_samples: int = 48) -> np.ndarray:
    """Line of sight (bool) from an observer to the cells ``[ij0, ij1)`` over ``height_rel`` (m above ground)."""
    i = np.arange(ij0[0], ij1[0])
    j = np.arange(ij0[1], ij1[1])
    X = grid.x_min_m + (i[:, None] + 0.5) * grid.resolution_m + 0 * j[None, :]
    Y = grid.y_min_m + (j[None, :] + 0.5) * grid.resolution_m + 0 * i[:, None]
    ox, oy = float(observer_xy[0]), float(observer_xy[1])
    s = np.linspace(0.02, 0.98, n_samples)[:, None, None]
    ij = grid.world_to_cell(np.stack([ox + s * (X - ox), oy + s * (Y - oy)], -1))
    ij = np.clip(ij, 0, np.array(grid.shape) - 1)
    h = height_rel[ij[..., 0], ij[..., 1]]
    line = eye_m + s * (target_m - eye_m)
    vis = ~np.any(h > line, axis=0)
    return vis & (np.hypot(X - ox, Y - oy) <= range_m)


class MapBuilder:
    """Incremental fused maps over ``bounds_m`` = (x0, y0, x1, y1) at ``resolution_m``."""

    def __init__(self, bounds_m, resolution_m: float = 0.5, threats: list[dict] | None = None,
                 mount_height_m: float = 0.6, z_bin_m: float = 0.25, z_range_m: tuple[float, float] = (-6.0, 14.0),
                 cover_min_m: float = 0.5, shelter_radius_m: float = 2.0, margin_m: float = 10.0,
                 window_m: float = 24.0):
        x0, y0, x1, y1 = (float(b) for b in bounds_m)
        self.grid = GridSpec.from_bounds(x0 - margin_m, y0 - margin_m, x1 + margin_m, y1 + margin_m, resolution_m)
        self.threats = threats or []
        self.mount = mount_height_m
        self.zb = z_bin_m
        self.z0 = z_range_m[0]
        self.nz = int(np.ceil((z_range_m[1] - z_range_m[0]) / z_bin_m))
        self.counts = np.zeros(self.grid.shape + (self.nz,), np.int32)
        self.cover_min = cover_min_m
        self.shelter_r = shelter_radius_m
        self.window_m = window_m
        self.pose: Pose2 | None = None
        self._layers = None

    def _columns(self):
        occ = self.counts > 0
        seen = occ.any(axis=2)
        lo = np.argmax(occ, axis=2)
        hi = self.nz - 1 - np.argmax(occ[:, :, ::-1], axis=2)
        zlo = self.z0 + (lo + 0.5) * self.zb
        zhi = self.z0 + (hi + 0.5) * self.zb
        return seen, zlo, zhi

    def add_scan(self, points_sensor: np.ndarray, pose: Pose2) -> None:
        """Fuse one scan ``(N, 3)`` (level sensor frame) taken at the estimated ``pose``."""
        p = np.asarray(points_sensor, dtype=np.float64)
        self.pose = pose
        self._layers = None
        if not len(p):
            return
        w = pose.transform_points(p)
        z = p[:, 2] + self.mount
        # vertical registration: the robot stands on the fused ground below it
        if self.counts.any():
            seen, zlo, _ = self._columns()
            ij = self.grid.world_to_cell(pose.xy)
            r = 6
            sl = (slice(max(ij[0] - r, 0), ij[0] + r + 1), slice(max(ij[1] - r, 0), ij[1] + r + 1))
            g = ndimage.minimum_filter(np.where(seen, zlo, np.inf), size=5)[sl]
            g = g[np.isfinite(g)]
            if g.size:
                z = z + float(np.median(g))
        ij = self.grid.world_to_cell(w[:, :2])
        k = np.floor((z - self.z0) / self.zb).astype(np.int64)
        ok = self.grid.in_bounds(ij) & (k >= 0) & (k < self.nz)
        flat = (ij[ok, 0] * self.grid.ny + ij[ok, 1]) * self.nz + k[ok]
        self.counts.reshape(-1)[:] += np.bincount(flat, minlength=self.counts.size).astype(np.int32)

    def maps(self, threat_xy: np.ndarray | None = None) -> MultiMap:
        """Current layers; ``threat_xy`` ``(M, 2)``: where the threats are now (default: first waypoints)."""
        g = self.grid
        seen, zlo, zhi = self._columns()
        height = np.where(seen, zhi, np.nan)
        ground = ndimage.minimum_filter(np.where(seen, zlo, np.inf), size=9, mode="nearest")
        ground = np.where(np.isfinite(ground), ground, 0.0)
        kg = np.clip(np.floor((ground + self.cover_min - self.z0) / self.zb).astype(np.int64) + 1, 0, self.nz)
        cs = np.concatenate([np.zeros(g.shape + (1,), np.int64), np.cumsum(self.counts, axis=2)], axis=2)
        tot = cs[:, :, -1]
        below = np.take_along_axis(cs, kg[:, :, None], axis=2)[:, :, 0]
        with np.errstate(invalid="ignore", divide="ignore"):
            cover = np.where(tot > 0, (tot - below) / np.maximum(tot, 1), np.nan)
        solid = np.nan_to_num(cover, nan=0.0) > 0.3
        dist = ndimage.distance_transform_edt(~solid) * g.resolution_m if solid.any() else np.full(g.shape, np.inf)
        shelter = np.clip(1.0 - dist / self.shelter_r, 0.0, 1.0)
        rel = np.where(seen, height - ground, 0.0)
        tau = np.zeros(g.shape)
        if self.pose is not None and self.threats:
            c = g.world_to_cell(self.pose.xy)
            r = int(np.ceil(0.5 * self.window_m / g.resolution_m))
            ij0 = (max(c[0] - r, 0), max(c[1] - r, 0))
            ij1 = (min(c[0] + r, g.nx), min(c[1] + r, g.ny))
            if ij1[0] > ij0[0] and ij1[1] > ij0[1]:
                win = np.zeros((ij1[0] - ij0[0], ij1[1] - ij0[1]), bool)
                for m, th in enumerate(self.threats):
                    xy = threat_xy[m] if threat_xy is not None else th["waypoints"][0]
                    win |= visibility_window(rel, g, xy, float(th.get("eye_height_m", 1.7)),
                                             float(th.get("range_m", 60.0)), ij0, ij1)
                tau[ij0[0]:ij1[0], ij0[1]:ij1[1]] = win
        return MultiMap(g, {"height": height, "cover": cover, "shelter": shelter, "tau": tau})
