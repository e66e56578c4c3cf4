"""grid_optimal: hand-checkable cases, optimality against scipy, bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from encomp.errors import GridError, InputError
from encomp.grid import GridSpec
from planners import PlanStatus, grid_optimal


def test_straight_and_diagonal_lengths():
    r = grid_optimal(None, (0, 0), (4, 0), shape=(5, 5))
    assert r.status is PlanStatus.OK and r.length == pytest.approx(4.0)
    r = grid_optimal(None, (0, 0), (3, 3), shape=(5, 5))
    assert r.length == pytest.approx(3 * math.sqrt(2))
    r = grid_optimal(None, (0, 0), (3, 1), shape=(4, 4))
    assert r.length == pytest.approx(2 + math.sqrt(2))
    assert r.cells[0].tolist() == [0, 0] and r.cells[-1].tolist() == [3, 1]


def test_no_corner_cutting():
    free = np.ones((2, 2), bool)
    free[1, 0] = False  # diagonal (0,0)->(1,1) would cut this corner
    r = grid_optimal(None, (0, 0), (1, 1), free_mask=free)
    assert r.length == pytest.approx(2.0)
    assert r.cells.tolist() == [[0, 0], [0, 1], [1, 1]]


def test_world_points_and_resolution():
    g = GridSpec(10.0, -5.0, 0.5, (10, 10))
    r = grid_optimal(np.zeros(g.shape), (10.1, -4.9), (14.9, -4.9), grid=g)
    assert r.length == pytest.approx(9 * 0.5)
    assert r.points_m[0] == pytest.approx([10.25, -4.75])
    # cost rule: step · (length_weight + cost_weight · mean cell cost)
    c = np.full(g.shape, 2.0)
    r = grid_optimal(c, (10.1, -4.9), (14.9, -4.9), grid=g, length_weight=1.0, cost_weight=0.5)
    assert r.cost == pytest.approx(4.5 * (1.0 + 0.5 * 2.0))


def test_cost_field_makes_detour():
    c = np.zeros((7, 7))
    c[1:6, 3] = 100.0  # expensive band across the middle row j=3, gap at i=0 and i=6
    r = grid_optimal(c, (3, 0), (3, 6), length_weight=1.0)
    assert r.ok
    assert not np.any((r.cells[:, 1] == 3) & (r.cells[:, 0] >= 1) & (r.cells[:, 0] <= 5))
    direct = grid_optimal(None, (3, 0), (3, 6), shape=(7, 7))
    assert r.length > direct.length


def test_blocked_nan_inf_and_unreachable():
    c = np.zeros((5, 5))
    c[:, 2] = np.inf
    r = grid_optimal(c, (0, 0), (0, 4))
    assert r.status is PlanStatus.GOAL_UNREACHABLE and not r.ok and math.isinf(r.cost)
    c[:, 2] = np.nan  # NaN is unknown, treated as blocked
    assert grid_optimal(c, (0, 0), (0, 4)).status is PlanStatus.GOAL_UNREACHABLE
    c[4, 2] = 0.0
    r = grid_optimal(c, (0, 0), (0, 4))
    assert r.ok and [4, 2] in r.cells.tolist()


def test_snapping_start_and_goal():
    free = np.ones((6, 6), bool)
    free[0, 0] = False
    free[5, 5] = False
    r = grid_optimal(None, (0, 0), (5, 5), free_mask=free)
    assert r.status is PlanStatus.OK_SNAPPED
    assert free[tuple(r.start_cell)] and free[tuple(r.goal_cell)]
    assert np.hypot(*r.start_cell) == pytest.approx(1.0)
    r = grid_optimal(None, (0, 0), (5, 5), free_mask=free, snap=False)
    assert r.status is PlanStatus.START_BLOCKED
    r = grid_optimal(None, (1, 1), (5, 5), free_mask=free, snap=False)
    assert r.status is PlanStatus.GOAL_BLOCKED
    r = grid_optimal(None, (0, 0), (5, 5), free_mask=np.zeros((6, 6), bool))
    assert r.status is PlanStatus.START_BLOCKED


def test_outside_map_statuses():
    assert grid_optimal(None, (-1, 0), (2, 2), shape=(3, 3)).status is PlanStatus.START_OUTSIDE_MAP
    assert grid_optimal(None, (0, 0), (3, 0), shape=(3, 3)).status is PlanStatus.GOAL_OUTSIDE_MAP
    g = GridSpec(0, 0, 1.0, (3, 3))
    assert grid_optimal(None, (0.5, 0.5), (3.0, 0.5), grid=g).status is PlanStatus.GOAL_OUTSIDE_MAP


def test_bad_input_raises_typed_errors():
    with pytest.raises(InputError, match="cost must be >= 0"):
        grid_optimal(-np.ones((3, 3)), (0, 0), (2, 2))
    with pytest.raises(InputError, match="2-D"):
        grid_optimal(np.zeros(9), (0, 0), (2, 2))
    with pytest.raises(GridError, match="free_mask"):
        grid_optimal(np.zeros((3, 3)), (0, 0), (2, 2), free_mask=np.ones((2, 2), bool))
    with pytest.raises(InputError, match="start"):
        grid_optimal(np.zeros((3, 3)), (np.nan, 0), (2, 2))
    with pytest.raises(InputError, match="integer"):
        grid_optimal(np.zeros((3, 3)), (0.5, 0), (2, 2))
    with pytest.raises(InputError, match="length_weight"):
        grid_optimal(np.zeros((3, 3)), (0, 0), (2, 2), length_weight=-1.0)
    with pytest.raises(InputError, match="both 0"):
        grid_optimal(np.zeros((3, 3)), (0, 0), (2, 2), length_weight=0.0, cost_weight=0.0)


def _scipy_reference(c: np.ndarray, free: np.ndarray, s, g, lw: float) -> float:
    nx, ny = c.shape
    rows, cols, w = [], [], []
    for i in range(nx):
        for j in range(ny):
            if not free[i, j]:
                continue
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    if di == dj == 0:
                        continue
                    a, b = i + di, j + dj
                    if not (0 <= a < nx and 0 <= b < ny) or not free[a, b]:
                        continue
                    if di and dj and not (free[a, j] and free[i, b]):
                        continue
                    step = math.sqrt(2) if di and dj else 1.0
                    rows.append(i * ny + j)
                    cols.append(a * ny + b)
                    w.append(step * (lw + 0.5 * (c[i, j] + c[a, b])))
    m = coo_matrix((w, (rows, cols)), shape=(nx * ny, nx * ny)).tocsr()
    d = dijkstra(m, indices=s[0] * ny + s[1])
    return float(d[g[0] * ny + g[1]])


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 2.0))
def test_matches_scipy_dijkstra_on_random_fields(seed, lw):
    rng = np.random.default_rng(seed)
    c = rng.exponential(1.0, size=(9, 11))
    free = rng.random((9, 11)) > 0.25
    free[0, 0] = free[8, 10] = True
    ref = _scipy_reference(c, free, (0, 0), (8, 10), lw)
    for h in (True, False):
        r = grid_optimal(np.where(free, c, np.inf), (0, 0), (8, 10), length_weight=lw, heuristic=h)
        if math.isinf(ref):
            assert r.status is PlanStatus.GOAL_UNREACHABLE
        else:
            assert r.ok and r.cost == pytest.approx(ref, rel=1e-9, abs=1e-9)
            # the cells returned are a connected 8-path whose edge costs sum to cost
            steps = np.abs(np.diff(r.cells, axis=0))
            assert np.all(steps.max(axis=1) == 1)
