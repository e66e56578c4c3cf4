"""The grid A* and the roadmap search on the branch-free heap give exactly what the
previous (swap heap, 2-D indexed) code gave: same g, same cells, same expansions,
ties included (the closed loop is bitwise reproducible). Both are checked through their
public entry points (:func:`planners.grid_optimal`, :func:`planners.roadmap.dijkstra_path_h`)
on fields with many ties, which pins the heap's tie order too."""
import math

import numba as nb
import numpy as np
import pytest

from planners import PlanStatus
from planners.grid_optimal import grid_optimal
from planners.roadmap import csr_adjacency, dijkstra_path_h, heuristic_to


# ---------------------------------------------------------------- the previous code, verbatim
@nb.njit(cache=True)
def _ref_push(hk, hv, n, key, val):
    i = n
    hk[i] = key
    hv[i] = val
    while i > 0:
        p = (i - 1) >> 1
        if hk[p] <= hk[i]:
            break
        hk[p], hk[i] = hk[i], hk[p]
        hv[p], hv[i] = hv[i], hv[p]
        i = p
    return n + 1


@nb.njit(cache=True)
def _ref_pop(hk, hv, n):
    key = hk[0]
    val = hv[0]
    n -= 1
    hk[0] = hk[n]
    hv[0] = hv[n]
    i = 0
    while True:
        l = 2 * i + 1
        if l >= n:
            break
        r = l + 1
        c = l
        if r < n and hk[r] < hk[l]:
            c = r
        if hk[i] <= hk[c]:
            break
        hk[c], hk[i] = hk[i], hk[c]
        hv[c], hv[i] = hv[i], hv[c]
        i = c
    return key, val, n


@nb.njit(cache=True)
def _ref_astar(free, cost, si, sj, gi, gj, lw, cw, hrate, use_h):
    nx, ny = free.shape
    N = nx * ny
    g = np.full(N, np.inf)
    parent = np.full(N, -1, dtype=np.int64)
    closed = np.zeros(N, dtype=np.bool_)
    cap = 8 * N + 8
    hk = np.empty(cap)
    hv = np.empty(cap, dtype=np.int64)
    s = si * ny + sj
    goal = gi * ny + gj
    g[s] = 0.0
    n = 0
    n = _ref_push(hk, hv, n, 0.0, s)
    expanded = 0
    di = np.array([1, -1, 0, 0, 1, 1, -1, -1])
    dj = np.array([0, 0, 1, -1, 1, -1, 1, -1])
    sq2 = math.sqrt(2.0)
    while n > 0:
        _, u, n = _ref_pop(hk, hv, n)
        if closed[u]:
            continue
        closed[u] = True
        expanded += 1
        if u == goal:
            break
        ui = u // ny
        uj = u - ui * ny
        cu = cost[ui, uj]
        for k in range(8):
            vi = ui + di[k]
            vj = uj + dj[k]
            if vi < 0 or vi >= nx or vj < 0 or vj >= ny:
                continue
            if not free[vi, vj]:
                continue
            if k >= 4:
                if not free[vi, uj] or not free[ui, vj]:
                    continue
                step = sq2
            else:
                step = 1.0
            v = vi * ny + vj
            if closed[v]:
                continue
            nd = g[u] + step * (lw + cw * 0.5 * (cu + cost[vi, vj]))
            if nd < g[v]:
                g[v] = nd
                parent[v] = u
                h = 0.0
                if use_h:
                    ai = abs(vi - gi)
                    aj = abs(vj - gj)
                    h = hrate * (max(ai, aj) + (sq2 - 1.0) * min(ai, aj))
                n = _ref_push(hk, hv, n, nd + h, v)
    return g, parent, expanded


def _ref_cells(parent, goal, ny):
    out = []
    v = goal
    while v >= 0:
        out.append((v // ny, v % ny))
        v = parent[v]
    return np.array(out[::-1], dtype=np.int64).reshape(-1, 2)


@nb.njit(cache=True)
def _ref_dijkstra(indptr, nbr, eid, w, src, dst, hvec):
    n = indptr.shape[0] - 1
    dist = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    done = np.zeros(n, dtype=np.bool_)
    cap = nbr.shape[0] + 8
    hk = np.empty(cap)
    hv = np.empty(cap, dtype=np.int64)
    dist[src] = 0.0
    h = _ref_push(hk, hv, 0, 0.0, src)
    while h > 0:
        _, u, h = _ref_pop(hk, hv, h)
        if done[u]:
            continue
        done[u] = True
        if u == dst:
            break
        du = dist[u]
        for p in range(indptr[u], indptr[u + 1]):
            v = nbr[p]
            if done[v]:
                continue
            c = w[eid[p]]
            if not math.isfinite(c):
                continue
            nd = du + c
            if nd < dist[v]:
                dist[v] = nd
                parent[v] = u
                h = _ref_push(hk, hv, h, nd + hvec[v], v)
    if not math.isfinite(dist[dst]):
        return np.zeros(0, dtype=np.int64)
    out = []
    v = dst
    while v >= 0:
        out.append(v)
        v = parent[v]
    return np.array(out[::-1], dtype=np.int64)


# ---------------------------------------------------------------- the tests
def _field(rng, nx, ny):
    kind = rng.integers(0, 3)
    if kind == 0:  # zero cost: many equal-cost paths (ties)
        c = np.zeros((nx, ny))
    elif kind == 1:  # few levels: ties in g
        c = rng.integers(0, 3, (nx, ny)).astype(np.float64) * 0.5
    else:
        c = rng.random((nx, ny)) * 3.0
    free = rng.random((nx, ny)) > rng.choice([0.0, 0.1, 0.3])
    return free, c


@pytest.mark.parametrize("seed", range(6))
def test_grid_astar_equals_the_previous_kernel(seed):
    rng = np.random.default_rng(seed)
    for _ in range(25):
        nx, ny = (int(x) for x in rng.integers(1, 40, 2))
        free, c = _field(rng, nx, ny)
        si, gi = rng.integers(0, nx, 2)
        sj, gj = rng.integers(0, ny, 2)
        free[si, sj] = True
        lw = float(rng.choice([1.0, 0.5, 0.0])) if c.any() else 1.0
        cmin = float(c[free].min())
        for use_h in (True, False):
            g_ref, par, exp_ref = _ref_astar(free, c, int(si), int(sj), int(gi), int(gj), lw, 1.0, lw + cmin, use_h)
            r = grid_optimal(c, (int(si), int(sj)), (int(gi), int(gj)), free_mask=free, length_weight=lw,
                             snap=False, heuristic=use_h)
            goal = int(gi) * ny + int(gj)
            if not free[gi, gj]:  # a blocked goal is a status, no search
                assert r.status is PlanStatus.GOAL_BLOCKED and math.isinf(g_ref[goal])
                continue
            if math.isinf(g_ref[goal]):  # unreachable: a status (no path, no expansion count)
                assert r.status is PlanStatus.GOAL_UNREACHABLE and math.isinf(r.cost) and r.cells.shape == (0, 2)
                continue
            assert r.expanded == exp_ref and r.cost == g_ref[goal]
            np.testing.assert_array_equal(r.cells, _ref_cells(par, goal, ny))


def test_roadmap_search_equals_the_previous_kernel():
    rng = np.random.default_rng(3)
    for _ in range(10):
        nodes = rng.uniform(0, 50, (300, 2))
        e = np.unique(np.sort(rng.integers(0, 300, (1500, 2)), axis=1), axis=0)
        e = e[e[:, 0] != e[:, 1]]
        w = np.round(np.hypot(*(nodes[e[:, 0]] - nodes[e[:, 1]]).T) * rng.uniform(1.0, 3.0, len(e)))  # ties
        w[rng.random(len(w)) < 0.05] = np.inf
        indptr, nbr, eid = csr_adjacency(300, e)
        for src, dst in rng.integers(0, 300, (10, 2)):
            for rate in (1.0, 0.0):
                hv = heuristic_to(nodes, dst, rate)
                np.testing.assert_array_equal(dijkstra_path_h(indptr, nbr, eid, w, src, dst, hv),
                                              _ref_dijkstra(indptr, nbr, eid, w, src, dst, hv))


def _corridor_reference(pts, grid, rate, phi, free, radius_m, length_weight):
    """corridor_path as first written: the search on the whole grid."""
    from planners.candidates import SHORTCUT_WINDOW
    from planners.costs import polyline_cost
    from planners.grid_optimal import grid_optimal
    from planners.roadmap import corridor_mask, shortcut

    mask = corridor_mask(pts, grid.nx, grid.ny, grid.x_min_m, grid.y_min_m, grid.resolution_m, radius_m)
    r = grid_optimal(np.where(free, (rate - length_weight), np.inf), pts[0], pts[-1], grid=grid,
                     free_mask=mask & free, length_weight=length_weight, snap=False)
    if not r.ok:
        return pts
    q = np.vstack([pts[0], r.points_m[1:-1], pts[-1]]) if len(r.points_m) > 2 else pts
    q = shortcut(np.ascontiguousarray(q), rate, phi, grid.x_min_m, grid.y_min_m, grid.resolution_m,
                 SHORTCUT_WINDOW)
    if polyline_cost(q, grid, rate, phi).cost < polyline_cost(pts, grid, rate, phi).cost:
        return q
    return pts


def test_corridor_search_on_its_bounding_box_equals_the_whole_grid_search():
    from planners.candidates import corridor_path
    from planners.costs import CostConfig, inflate_blocked, rate_field
    from planners.synthetic import synthetic_field

    n_improved = 0
    for seed in range(4):
        rng = np.random.default_rng(seed)
        f = synthetic_field(rng, n=90)
        cc = CostConfig()
        blocked = inflate_blocked(f.obstacle, f.grid.resolution_m, cc.robot_radius_m)
        rate = rate_field(f.phi, blocked, cc)
        free = np.isfinite(rate)
        for _ in range(6):
            m = int(rng.integers(2, 6))
            pts = np.vstack([f.start_xy, rng.uniform(2.0, 43.0, (m - 2, 2)), f.goal_xy]) if m > 2 else \
                np.vstack([f.start_xy, f.goal_xy])
            if rng.random() < 0.3:  # a corridor that leaves the start outside, or a start in an obstacle
                pts[0] = rng.uniform(0.0, 45.0, 2)
            for radius in (1.0, 4.0, 8.0):
                got = corridor_path(pts, f.grid, rate, f.phi, free, radius, cc.length_weight)
                want = _corridor_reference(pts, f.grid, rate, f.phi, free, radius, cc.length_weight)
                np.testing.assert_array_equal(got, want)
                n_improved += got is not pts
    assert n_improved > 10  # the corridor search did replace paths (the test is not vacuous)
