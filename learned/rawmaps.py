"""Maps from LiDAR returns for dataset building when the perception/ATAVE stages are absent (layer 3).

:class:`MapBuilder` fuses scans (sensor-frame points placed with the *estimated*
pose) into a dense column-count grid (cells × height bins) and derives world
layers: ``height`` (m above the local ground of the highest return below
``body_top_m``, i.e. what a ground robot can hit; NaN unobserved; the ground is
the minimum return over ``ground_cells`` × ``ground_cells`` cells), ``cover`` (the paper's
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

import numba
import numpy as np
from scipy import ndimage

from encomp.geometry import Pose2
from encomp.grid import GridSpec
from encomp.maps import MultiMap

__all__ = ["MapBuilder", "visibility_window"]


@numba.njit(cache=True)
def _los_window(h, oi, oj, eye, target, rng_cells, i0, j0, i1, j1):  # pragma: no cover (numba)
    out = np.zeros((i1 - i0, j1 - j0), np.bool_)
    nx, ny = h.shape
    for i in range(i0, i1):
        for j in range(j0, j1):
            ci, cj = i + 0.5, j + 0.5
            di, dj = ci - oi, cj - oj
            d = np.sqrt(di * di + dj * dj)
            if d > rng_cells:
                continue
            n = int(d) + 1
            ok = True
            for k in range(1, n):
                t = k / n
                a = int(oi + t * di)
                b = int(oj + t * dj)
                if a < 0 or b < 0 or a >= nx or b >= ny:
                    continue
                if (a == i and b == j):
                    continue
                if h[a, b] > eye + t * (target - eye):
                    ok = False
                    break
            out[i - i0, j - j0] = ok
    return out


def visibility_window(height_rel: np.ndarray, grid: GridSpec, observer_xy, eye_m: float, range_m: float,
                      ij0: tuple[int, int], ij1: tuple[int, int], target_m: float = 0.5) -> np.ndarray:
    """Line of sight (bool) from an observer to the cells ``[ij0, ij1)`` over ``height_rel`` (m above ground).

    Marches one sample per cell length along each ray (numba); the target cell itself does not occlude.
    """
    r = grid.resolution_m
    oi = (float(observer_xy[0]) - grid.x_min_m) / r
    oj = (float(observer_xy[1]) - grid.y_min_m) / r
    h = np.ascontiguousarray(np.nan_to_num(height_rel, nan=0.0), dtype=np.float64)
    return _los_window(h, oi, oj, float(eye_m), float(target_m), float(range_m) / r,
                       int(ij0[0]), int(ij0[1]), int(ij1[0]), int(ij1[1]))


class MapBuilder:
    """Maps over ``bounds_m`` = (x0, y0, x1, y1) at ``resolution_m`` from the latest scan
    (``fuse=False``, the default: per-step maps, z relative to the robot's ground) or
    fused over all scans (``fuse=True``; needs a pose estimate good to a few cm: with
    GPS-corrected odometry (~1 m error) and hills, fusion smears obstacles into free
    space; measured 31 % false swept-collision labels on clear drives vs 3 % unfused).

    ``height`` and the ground estimate cover the whole grid (per-cell z extremes are
    kept incrementally); ``cover``/``shelter``/``tau`` are evaluated in a square of
    ``2 · window_m`` around the latest pose (NaN / 0 outside), which is all a
    robot-centric crop, its augmented copies and the reward terms read.
    """

    def __init__(self, bounds_m, resolution_m: float = 0.5, threats: list[dict] | None = None,
                 mount_height_m: float = 0.6, z_bin_m: float = 0.25, z_range_m: tuple[float, float] = (-6.0, 14.0),
                 cover_min_m: float = 0.5, shelter_radius_m: float = 2.0, margin_m: float = 10.0,
                 window_m: float = 30.0, body_top_m: float = 2.0, ground_cells: int = 5,
                 fuse: bool = False):
        x0, y0, x1, y1 = (float(b) for b in bounds_m)
        self.grid = GridSpec.from_bounds(x0 - margin_m, y0 - margin_m, x1 + margin_m, y1 + margin_m, resolution_m)
        self.threats = threats or []
        self.mount = mount_height_m
        self.zb = z_bin_m
        self.z0 = z_range_m[0]
        self.nz = int(np.ceil((z_range_m[1] - z_range_m[0]) / z_bin_m))
        self.counts = np.zeros(self.grid.shape + (self.nz,), np.int32)
        self.zmin = np.full(self.grid.shape, np.inf)
        self.zmax = np.full(self.grid.shape, -np.inf)
        self.cover_min = cover_min_m
        self.shelter_r = shelter_radius_m
        self.window_m = window_m
        self.body_top = body_top_m
        self.ground_cells = ground_cells
        self.fuse = fuse
        self.pose: Pose2 | None = None

    def _ground(self) -> np.ndarray:
        g = ndimage.minimum_filter(self.zmin, size=self.ground_cells, mode="nearest")
        return np.where(np.isfinite(g), g, 0.0)

    def add_scan(self, points_sensor: np.ndarray, pose: Pose2) -> None:
        """Fuse one scan ``(N, 3)`` (level sensor frame) taken at the estimated ``pose``."""
        p = np.asarray(points_sensor, dtype=np.float64)
        self.pose = pose
        if not len(p):
            return
        w = pose.transform_points(p)
        z = p[:, 2] + self.mount
        g = self.grid
        c = g.world_to_cell(pose.xy)
        if not self.fuse:
            self.counts[:] = 0
            self.zmin[:] = np.inf
            self.zmax[:] = -np.inf
        elif g.in_bounds(c) and np.isfinite(self.zmin).any():
            # vertical registration: the robot stands on the fused ground below it
            r = 6
            sl = (slice(max(c[0] - r, 0), c[0] + r + 1), slice(max(c[1] - r, 0), c[1] + r + 1))
            loc = self.zmin[sl]
            loc = loc[np.isfinite(loc)]
            if loc.size:
                z = z + float(np.percentile(loc, 10))
        ij = g.world_to_cell(w[:, :2])
        k = np.floor((z - self.z0) / self.zb).astype(np.int64)
        ok = g.in_bounds(ij) & (k >= 0) & (k < self.nz)
        ij, k, z = ij[ok], k[ok], z[ok]
        cell = ij[:, 0] * g.ny + ij[:, 1]
        np.minimum.at(self.zmin.reshape(-1), cell, z)
        np.maximum.at(self.zmax.reshape(-1), cell, z)
        np.add.at(self.counts.reshape(-1), cell * self.nz + k, 1)

    def maps(self, threat_xy: np.ndarray | None = None) -> MultiMap:
        """Current layers; ``threat_xy`` ``(M, 2)``: where the threats are now (default: first waypoints)."""
        g = self.grid
        seen = np.isfinite(self.zmax)
        height = np.full(g.shape, np.nan)  # filled in the window below
        ground = self._ground()
        rel = np.where(seen, self.zmax - ground, 0.0)
        cover = np.full(g.shape, np.nan)
        shelter = np.zeros(g.shape)
        tau = np.zeros(g.shape)
        if self.pose is not None:
            c = g.world_to_cell(self.pose.xy)
            r = int(np.ceil(self.window_m / g.resolution_m))
            i0, j0 = max(c[0] - r, 0), max(c[1] - r, 0)
            i1, j1 = min(c[0] + r, g.nx), min(c[1] + r, g.ny)
            if i1 > i0 and j1 > j0:
                cnt = self.counts[i0:i1, j0:j1]
                gw = ground[i0:i1, j0:j1]
                kg = np.clip(np.floor((gw + self.cover_min - self.z0) / self.zb).astype(np.int64) + 1, 0, self.nz)
                cs = np.concatenate([np.zeros(gw.shape + (1,), np.int64), np.cumsum(cnt, axis=2)], axis=2)
                tot = cs[:, :, -1]
                below = np.take_along_axis(cs, kg[:, :, None], axis=2)[:, :, 0]
                with np.errstate(invalid="ignore", divide="ignore"):
                    cw = np.where(tot > 0, (tot - below) / np.maximum(tot, 1), np.nan)
                cover[i0:i1, j0:j1] = cw
                # height of what a ground robot can hit: returns below ground + body_top_m
                # (a tree crown above the robot is not an obstacle; LOS below still uses it)
                kt = np.floor((gw + self.body_top - self.z0) / self.zb).astype(np.int64)
                kidx = np.arange(self.nz)[None, None, :]
                top = np.where((cnt > 0) & (kidx < kt[:, :, None]), kidx, -1).max(axis=2)
                hb = np.where(top >= 0, self.z0 + (top + 0.5) * self.zb, np.nan)
                height[i0:i1, j0:j1] = np.maximum(hb - gw, 0.0)
                solid = np.nan_to_num(cw, nan=0.0) > 0.3
                if solid.any():
                    dist = ndimage.distance_transform_edt(~solid) * g.resolution_m
                    shelter[i0:i1, j0:j1] = np.clip(1.0 - dist / self.shelter_r, 0.0, 1.0)
                if self.threats:
                    win = np.zeros((i1 - i0, j1 - j0), bool)
                    for m, th in enumerate(self.threats):
                        xy = threat_xy[m] if threat_xy is not None else th["waypoints"][0]
                        win |= visibility_window(rel, g, xy, float(th.get("eye_height_m", 1.7)),
                                                 float(th.get("range_m", 60.0)), (i0, j0), (i1, j1))
                    tau[i0:i1, j0:j1] = win
        return MultiMap(g, {"height": height, "cover": cover, "shelter": shelter, "tau": tau})
