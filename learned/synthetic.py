"""Synthetic map worlds and exploration drives for tests and quick training (layer 3).

Not a simulator: a world here is already a :class:`MultiMap` (cover, shelter,
height, tau) drawn from rectangles and discs with a few observers, and a drive
is a unicycle following wandering waypoints. It lets the dataset builder, the
trainer and the critic be exercised without the LiDAR simulator, perception and
ATAVE; the shipped critic is trained on what the real pipeline produces when
that is available (see ``learned/weights/critic.json``).
"""
from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from encomp.geometry import Pose2, wrap_angle
from encomp.grid import GridSpec
from encomp.maps import MultiMap

from learned.dataset import LogSource

__all__ = ["synthetic_world", "synthetic_drive", "synthetic_logs", "visibility_tau"]


def visibility_tau(height: np.ndarray, grid: GridSpec, observers: np.ndarray, range_m: float = 35.0,
                   eye_m: float = 1.7, target_m: float = 0.5, n_samples: int = 48) -> np.ndarray:
    """``τ(c) = max_j v(c, o_j)``: line of sight over ``height`` from each observer (belief 1)."""
    X, Y = grid.cell_centers()
    tau = np.zeros(grid.shape)
    s = np.linspace(0.02, 0.98, n_samples)[:, None, None]
    for ox, oy in observers:
        px = ox + s * (X - ox)
        py = oy + s * (Y - oy)
        ij = grid.world_to_cell(np.stack([px, py], -1))
        ij = np.clip(ij, 0, np.array(grid.shape) - 1)
        h = height[ij[..., 0], ij[..., 1]]
        line = eye_m + s * (target_m - eye_m)
        vis = ~np.any(h > line, axis=0)
        d = np.hypot(X - ox, Y - oy)
        tau = np.maximum(tau, (vis & (d <= range_m)).astype(float))
    return tau


def synthetic_world(rng: np.random.Generator, size_m: float = 80.0, resolution_m: float = 0.5,
                    n_boxes: int = 14, n_trees: int = 25, n_threats: int = 2) -> MultiMap:
    """A random map world: buildings/walls (rectangles), trees/bushes (discs), observers."""
    grid = GridSpec(0.0, 0.0, resolution_m, (int(size_m / resolution_m),) * 2)
    X, Y = grid.cell_centers()
    height = np.zeros(grid.shape)
    cover = np.zeros(grid.shape)
    for _ in range(n_boxes):
        cx, cy = rng.uniform(0, size_m, 2)
        if rng.random() < 0.4:  # wall
            w, l = rng.uniform(0.3, 0.6), rng.uniform(4, 12)
        else:
            w, l = rng.uniform(2, 8), rng.uniform(2, 8)
        th = rng.uniform(0, np.pi)
        u = (X - cx) * math.cos(th) + (Y - cy) * math.sin(th)
        v = -(X - cx) * math.sin(th) + (Y - cy) * math.cos(th)
        m = (np.abs(u) <= l / 2) & (np.abs(v) <= w / 2)
        height[m] = np.maximum(height[m], rng.uniform(1.2, 6.0))
        cover[m] = 1.0
    for _ in range(n_trees):
        cx, cy = rng.uniform(0, size_m, 2)
        r = rng.uniform(0.3, 1.5)
        m = np.hypot(X - cx, Y - cy) <= r
        height[m] = np.maximum(height[m], rng.uniform(1.0, 5.0))
        cover[m] = np.maximum(cover[m], rng.uniform(0.5, 1.0))
    obs = rng.uniform(0.1 * size_m, 0.9 * size_m, (n_threats, 2))
    # keep observers off obstacles
    tau = visibility_tau(height, grid, obs)
    dist = ndimage.distance_transform_edt(cover < 0.5) * resolution_m
    shelter = np.clip(1.0 - dist / 2.0, 0.0, 1.0)
    return MultiMap(grid, {"height": height, "cover": cover, "shelter": shelter, "tau": tau})


def synthetic_drive(world: MultiMap, rng: np.random.Generator, n_steps: int = 200, dt_s: float = 1.0,
                    substeps: int = 10) -> np.ndarray:
    """Teleoperator-like goal-free drive: wandering waypoints, varied speed, command noise.

    Returns ``(n_steps, 3)`` poses at the decision period. The robot avoids cells
    taller than 0.5 m by re-picking a waypoint when the next step would enter one
    (so it drives *beside* cover, not through it).
    """
    g = world.grid
    h = world["height"]
    free = np.argwhere(h < 0.3)
    def pick():
        i, j = free[rng.integers(len(free))]
        return g.cell_to_world(np.array([i, j]))
    x, y = pick()
    yaw = rng.uniform(-np.pi, np.pi)
    wp = pick()
    speed = rng.uniform(0.4, 2.0)
    out = np.zeros((n_steps, 3))
    for k in range(n_steps):
        out[k] = (x, y, yaw)
        if np.hypot(wp[0] - x, wp[1] - y) < 2.0 or rng.random() < 0.03:
            wp = pick()
            speed = rng.uniform(0.4, 2.0)
        desired = math.atan2(wp[1] - y, wp[0] - x)
        w = float(np.clip(1.5 * wrap_angle(desired - yaw) + rng.normal(0, 0.25), -1.5, 1.5))
        v = float(np.clip(speed * (1.0 - 0.5 * abs(w) / 1.5) + rng.normal(0, 0.1), 0.0, 2.0))
        for _ in range(substeps):
            d = dt_s / substeps
            nx, ny = x + v * d * math.cos(yaw), y + v * d * math.sin(yaw)
            ij = g.world_to_cell(np.array([nx, ny]))
            if not g.in_bounds(ij) or h[ij[0], ij[1]] > 0.5:
                wp = pick()
                v = 0.0
                nx, ny = x, y
            x, y = nx, ny
            yaw = float(wrap_angle(yaw + w * d))
    return out


def synthetic_logs(n_worlds: int, seed: int, n_steps: int = 200, dt_s: float = 1.0):
    """Yield :class:`LogSource` s over fresh synthetic worlds (static maps per world)."""
    for k in range(n_worlds):
        rng = np.random.default_rng([seed, k])
        world = synthetic_world(rng)
        poses = synthetic_drive(world, rng, n_steps=n_steps, dt_s=dt_s)
        yield LogSource(poses=poses, maps_at=lambda t, w=world: w, name=f"synthetic-{seed}-{k}")
