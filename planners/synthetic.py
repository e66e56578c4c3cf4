"""Synthetic cost fields for tests and benchmarks (layer 3, no simulator).

:func:`synthetic_field` makes a reproducible 2-D world: rectangular obstacles,
a few point threats and a φ-like field ``exp(-d²/2σ²)`` around each threat,
occluded behind obstacles by a coarse shadow test (the point is a field that
has structure, not an exact viewshed).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from encomp.grid import GridSpec

__all__ = ["SyntheticField", "synthetic_field"]


@dataclass(frozen=True)
class SyntheticField:
    """A synthetic planning problem: ``grid``, ``obstacle`` (bool), ``phi`` in [0, 1], ``start``/``goal`` xy (m)."""

    grid: GridSpec
    obstacle: np.ndarray
    phi: np.ndarray
    start_xy: np.ndarray
    goal_xy: np.ndarray
    threats_xy: np.ndarray


def synthetic_field(rng: np.random.Generator, n: int = 200, resolution_m: float = 0.5, n_boxes: int = 25,
                    n_threats: int = 3, sigma_m: float = 20.0) -> SyntheticField:
    """A random ``n``×``n`` world with boxes and threats; start and goal in opposite corners."""
    grid = GridSpec(0.0, 0.0, resolution_m, (n, n))
    size = n * resolution_m
    obstacle = np.zeros((n, n), dtype=bool)
    margin = int(0.1 * n)
    for _ in range(n_boxes):
        w, h = rng.integers(max(2, n // 40), max(3, n // 8), size=2)
        i, j = rng.integers(margin, n - margin - 1, size=2)
        obstacle[i:i + w, j:j + h] = True
    X, Y = grid.cell_centers()
    threats = rng.uniform(0.25 * size, 0.75 * size, size=(n_threats, 2))
    phi = np.zeros((n, n))
    for tx, ty in threats:
        d2 = (X - tx) ** 2 + (Y - ty) ** 2
        vis = _shadow(obstacle, grid, tx, ty)
        phi = np.maximum(phi, np.exp(-d2 / (2 * sigma_m ** 2)) * vis)
    start = np.array([0.05 * size, 0.05 * size])
    goal = np.array([0.95 * size, 0.95 * size])
    obstacle[grid.world_to_cell(start)[0], grid.world_to_cell(start)[1]] = False
    obstacle[grid.world_to_cell(goal)[0], grid.world_to_cell(goal)[1]] = False
    return SyntheticField(grid, obstacle, phi, start, goal, threats)


def _shadow(obstacle: np.ndarray, grid: GridSpec, tx: float, ty: float, samples: int = 48) -> np.ndarray:
    """1 where the straight line from the threat to the cell centre crosses no obstacle, else 0."""
    X, Y = grid.cell_centers()
    vis = np.ones(obstacle.shape)
    for t in np.linspace(0.02, 0.98, samples):
        px = tx + t * (X - tx)
        py = ty + t * (Y - ty)
        ij = grid.world_to_cell(np.stack([px, py], axis=-1))
        vis[obstacle[ij[..., 0], ij[..., 1]]] = 0.0
    return vis
