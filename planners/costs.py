"""The planning objective on a grid, and the numba kernels that evaluate it (layer 3).

Objective of a polyline ``ξ`` (what every planner here minimises or reports):

    J(ξ) = ∫_ξ (length_weight + phi_weight · φ(x)) ds

``φ`` is a per-cell field (ATAVE's cover-aware threat, or any non-negative
cost layer), constant over each cell (the paper's projection rule). The
integral is exact: every cell a segment crosses contributes its rate times
the length of the segment inside it (grid traversal). Blocked cells
(obstacles inflated by the robot radius) have an infinite rate, so a polyline
that touches one, or passes exactly through a blocked corner, costs ``inf``:
collision checks are exact on the inflated grid, not sampled.

The grid reference (:func:`planners.grid_optimal`) uses the trapezoid rule of
the same integrand on cell centres; :func:`polyline_cost` re-evaluates any
path (grid or sampled) with the one integrator so ratios compare like with like.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from scipy import ndimage

from encomp._memo import LastResults
from encomp._validate import check_fields, non_negative
from encomp.errors import InputError
from encomp.grid import GridSpec

__all__ = [
    "CostConfig", "inflate_blocked", "rate_field", "polyline_cost", "PathCost",
]


@dataclass(frozen=True)
class CostConfig:
    """Weights of ``J = ∫ (length_weight + phi_weight·φ) ds`` and the robot footprint.

    Attributes:
        length_weight: cost per metre of travel (>= 0).
        phi_weight: cost per metre per unit φ (>= 0). φ is in [0, 1] from ATAVE;
            10 means one metre in full view costs as much as 10 m in cover.
        robot_radius_m: obstacles are inflated by this radius (m, >= 0).
        unknown_phi: φ used where the φ layer is NaN (unobserved), >= 0.
            Pessimistic default: an unobserved cell is assumed fully exposed.

    Raises:
        ConfigError: a negative field, or both weights 0.
    """

    length_weight: float = 1.0
    phi_weight: float = 10.0
    robot_radius_m: float = 0.33
    unknown_phi: float = 1.0

    def __post_init__(self) -> None:
        check_fields(self, length_weight=non_negative, phi_weight=non_negative,
                     robot_radius_m=non_negative, unknown_phi=non_negative)
        if self.length_weight == 0 and self.phi_weight == 0:
            from encomp.errors import ConfigError
            raise ConfigError("CostConfig.length_weight and phi_weight are both 0")


def inflate_blocked(obstacle: np.ndarray, resolution_m: float, radius_m: float) -> np.ndarray:
    """Cells whose centre is closer than ``radius_m + resolution_m/2`` to an obstacle cell centre.

    Args:
        obstacle: ``(nx, ny)`` bool, True = obstacle.
    Returns:
        ``(nx, ny)`` bool blocked mask (obstacles grown by the robot radius). The
        half-cell term accounts for the obstacle filling its whole cell.
    """
    obstacle = np.asarray(obstacle, dtype=bool)
    if not obstacle.any() or radius_m <= 0:
        return obstacle.copy()
    # the obstacle layer rarely changes between replans, and the planner and the replan
    # hysteresis inflate the same one each cycle: the EDT is memoized on its content
    return _INFLATE(obstacle, float(resolution_m), float(radius_m))


def _inflate_uncached(obstacle: np.ndarray, resolution_m: float, radius_m: float) -> np.ndarray:
    # the offsets (di, dj) whose centre distance passes the test, evaluated as the EDT's
    # sqrt(di² + dj²) would be: a few of them (the robot radius is under a cell or two) make
    # the inflation a handful of shifted ORs, exactly the thresholded EDT
    reach = int(math.ceil((radius_m + 0.5 * resolution_m) / resolution_m)) + 1
    k = np.arange(-reach, reach + 1)
    di, dj = np.meshgrid(k, k, indexing="ij")
    d = np.sqrt((di * di + dj * dj).astype(np.float64))
    ok = d * resolution_m < radius_m + 0.5 * resolution_m
    if ok.sum() > 25:
        d_cells = ndimage.distance_transform_edt(~obstacle)
        return d_cells * resolution_m < radius_m + 0.5 * resolution_m
    out = np.zeros_like(obstacle)
    nx, ny = obstacle.shape
    for a, b in zip(di[ok], dj[ok]):
        a, b = int(a), int(b)
        # out[i, j] |= obstacle[i - a, j - b] where both are on the map
        out[max(a, 0): nx + min(a, 0), max(b, 0): ny + min(b, 0)] |= \
            obstacle[max(-a, 0): nx + min(-a, 0), max(-b, 0): ny + min(-b, 0)]
    return out


_INFLATE = LastResults(_inflate_uncached, size=2)


def rate_field(phi: np.ndarray | None, blocked: np.ndarray, cfg: CostConfig, name: str = "phi") -> np.ndarray:
    """Per-cell integrand ``length_weight + phi_weight·φ`` (float64), ``inf`` on blocked cells.

    NaN φ becomes ``cfg.unknown_phi``; ``+inf`` φ blocks the cell.

    Raises:
        InputError: φ has negative values or ``-inf`` (names the layer and the value).
    """
    blocked = np.asarray(blocked, dtype=bool)
    if phi is not None and not isinstance(phi, np.ndarray):
        phi = np.asarray(phi)
    # built up to three times per replan from the same φ and mask (planner, candidate
    # generator, replan hysteresis): memoized on their content
    return _RATE(phi, blocked, cfg, name)


def _rate_field_uncached(phi, blocked: np.ndarray, cfg: CostConfig, name: str) -> np.ndarray:
    if phi is None:
        p = np.zeros(blocked.shape)
    else:
        p = np.array(phi, dtype=np.float64, copy=True)
        if p.shape != blocked.shape:
            raise InputError(f"layer '{name}' has shape {p.shape}, expected {blocked.shape}")
        fin = np.isfinite(p)
        if np.any(p[fin] < 0) or np.any(np.isneginf(p)):
            bad = float(np.nanmin(p))
            raise InputError(f"layer '{name}' must be >= 0, min is {bad!r}")
        p[np.isnan(p)] = cfg.unknown_phi
    rate = cfg.length_weight + cfg.phi_weight * p
    rate[blocked | np.isposinf(p)] = np.inf
    return rate


_RATE = LastResults(_rate_field_uncached, size=2)


@nb.njit(cache=True)
def _seg_integral(ax, ay, bx, by, rate, phi, x0, y0, res):
    """Exact integral of the cell-wise constant ``rate`` and ``phi`` along segment a->b.

    Walks every cell the segment crosses (Amanatides-Woo traversal), so the
    collision check is exact too: a segment that touches any blocked cell, or
    passes exactly through the corner of one, costs ``inf``.
    Returns ``(J, ∫φ ds, length)``.
    """
    nx, ny = rate.shape
    fx = (ax - x0) / res
    fy = (ay - y0) / res
    gx = (bx - x0) / res
    gy = (by - y0) / res
    L = math.sqrt((bx - ax) ** 2 + (by - ay) ** 2)
    i = int(math.floor(fx))
    j = int(math.floor(fy))
    ie = int(math.floor(gx))
    je = int(math.floor(gy))
    if i < 0 or i >= nx or j < 0 or j >= ny or not math.isfinite(rate[i, j]):
        return np.inf, np.inf, L
    if L == 0.0:
        return 0.0, 0.0, 0.0
    dx = gx - fx
    dy = gy - fy
    si = 1 if dx > 0 else -1
    sj = 1 if dy > 0 else -1
    if dx != 0.0:
        tmx = ((i + (1 if dx > 0 else 0)) - fx) / dx
        tdx = 1.0 / abs(dx)
    else:
        tmx = np.inf
        tdx = np.inf
    if dy != 0.0:
        tmy = ((j + (1 if dy > 0 else 0)) - fy) / dy
        tdy = 1.0 / abs(dy)
    else:
        tmy = np.inf
        tdy = np.inf
    t = 0.0
    acc = 0.0
    accp = 0.0
    n_max = abs(ie - i) + abs(je - j) + 2
    for _ in range(n_max):
        tn = min(tmx, tmy, 1.0)
        acc += rate[i, j] * (tn - t)
        accp += phi[i, j] * (tn - t)
        if tn >= 1.0 or (i == ie and j == je):
            break
        t = tn
        if tmx < tmy:
            i += si
            tmx += tdx
        elif tmy < tmx:
            j += sj
            tmy += tdy
        else:  # exactly through a corner: both side cells must be free
            if not (0 <= i + si < nx and 0 <= j < ny and math.isfinite(rate[i + si, j])):
                return np.inf, np.inf, L
            if not (0 <= i < nx and 0 <= j + sj < ny and math.isfinite(rate[i, j + sj])):
                return np.inf, np.inf, L
            i += si
            j += sj
            tmx += tdx
            tmy += tdy
        if i < 0 or i >= nx or j < 0 or j >= ny or not math.isfinite(rate[i, j]):
            return np.inf, np.inf, L
    return acc * L, accp * L, L


@nb.njit(cache=True)
def _polyline(pts, rate, phi, x0, y0, res):
    J = 0.0
    P = 0.0
    L = 0.0
    for k in range(pts.shape[0] - 1):
        a, b, c = _seg_integral(pts[k, 0], pts[k, 1], pts[k + 1, 0], pts[k + 1, 1], rate, phi, x0, y0, res)
        J += a
        P += b
        L += c
    return J, P, L


@nb.njit(cache=True)
def edge_costs(nodes, edges, rate, phi, x0, y0, res):
    """Objective of every roadmap edge ``(E, 2)`` -> ``(E,)`` (``inf`` where blocked)."""
    E = edges.shape[0]
    out = np.empty(E)
    for e in range(E):
        u = edges[e, 0]
        v = edges[e, 1]
        out[e] = _seg_integral(nodes[u, 0], nodes[u, 1], nodes[v, 0], nodes[v, 1], rate, phi, x0, y0, res)[0]
    return out


@nb.njit(cache=True)
def edge_costs_reusing(nodes, edges, rate, phi, x0, y0, res, rate_prev, phi_prev, w_prev):
    """:func:`edge_costs`, taking ``w_prev[e]`` for every edge whose cells (the box of its end
    cells, three cells wider) hold the same ``rate`` and ``phi`` bits as ``rate_prev``/``phi_prev``:
    a segment's integral reads no cell outside that box, so the reused values are exact."""
    nx, ny = rate.shape
    sat = np.zeros((nx + 1, ny + 1), dtype=np.int64)  # summed-area table of changed cells
    rb = rate.reshape(-1).view(np.uint64)
    pb = phi.reshape(-1).view(np.uint64)
    rpb = rate_prev.reshape(-1).view(np.uint64)
    ppb = phi_prev.reshape(-1).view(np.uint64)
    for i in range(nx):
        row = 0
        for j in range(ny):
            k = i * ny + j
            row += 1 if (rb[k] != rpb[k] or pb[k] != ppb[k]) else 0
            sat[i + 1, j + 1] = sat[i, j + 1] + row
    E = edges.shape[0]
    out = np.empty(E)
    for e in range(E):
        u = edges[e, 0]
        v = edges[e, 1]
        ax = nodes[u, 0]
        ay = nodes[u, 1]
        bx = nodes[v, 0]
        by = nodes[v, 1]
        ia = int(math.floor((ax - x0) / res))
        ja = int(math.floor((ay - y0) / res))
        ib = int(math.floor((bx - x0) / res))
        jb = int(math.floor((by - y0) / res))
        # the traversal may step past the end cell on rounding and checks the side cells of a
        # corner crossing: three cells of margin cover both
        i0 = max(0, min(ia, ib) - 3)
        i1 = min(nx - 1, max(ia, ib) + 3)
        j0 = max(0, min(ja, jb) - 3)
        j1 = min(ny - 1, max(ja, jb) + 3)
        if i0 > i1 or j0 > j1:
            out[e] = _seg_integral(ax, ay, bx, by, rate, phi, x0, y0, res)[0]
            continue
        n_changed = sat[i1 + 1, j1 + 1] - sat[i0, j1 + 1] - sat[i1 + 1, j0] + sat[i0, j0]
        if n_changed == 0:
            out[e] = w_prev[e]
        else:
            out[e] = _seg_integral(ax, ay, bx, by, rate, phi, x0, y0, res)[0]
    return out


@dataclass(frozen=True)
class PathCost:
    """Objective of a polyline: ``cost`` (J), ``phi_cost`` (∫φ ds), ``length_m``, ``collision_free``."""

    cost: float
    phi_cost: float
    length_m: float
    collision_free: bool


def polyline_cost(points_m: np.ndarray, grid: GridSpec, rate: np.ndarray, phi: np.ndarray) -> PathCost:
    """Evaluate ``J`` along a world polyline ``(N, 2)`` on ``rate`` (from :func:`rate_field`).

    ``phi`` is the φ field with NaN already replaced (used for ``phi_cost``).
    """
    pts = np.ascontiguousarray(np.asarray(points_m, dtype=np.float64)[:, :2])
    if pts.shape[0] == 0:
        return PathCost(math.inf, math.inf, 0.0, False)
    J, P, L = _polyline(pts, rate, phi, grid.x_min_m, grid.y_min_m, grid.resolution_m)
    return PathCost(float(J), float(P), float(L), bool(math.isfinite(J)))
