"""Grid-optimal reference planner: A*/Dijkstra on 8-connected cells (layer 3).

The rule (written once, used by every comparison in encomp-nav):

* moves go to the 8 neighbours; straight steps have length 1, diagonal steps
  √2 (times ``grid.resolution_m`` when a grid is given);
* no corner cutting: a diagonal step ``(i, j) -> (i+di, j+dj)`` is allowed only
  when both side cells ``(i+di, j)`` and ``(i, j+dj)`` are free;
* edge cost ``= step_length · (length_weight + cost_weight · (c_u + c_v) / 2)``:
  the trapezoid rule for ``∫ (length_weight + cost_weight · c) ds``, the same
  objective the sampled candidates minimise;
* blocked cells: ``cost`` not finite (``inf`` or NaN: NaN means unknown and is
  treated as blocked here) or ``free_mask`` False.

With ``cost=None`` (all zeros) and ``length_weight=1`` the result is the
octile shortest path, which reproduces the optimal lengths of the MovingAI
grid benchmarks (tests/planners/test_grid_optimal.py checks every scenario of
``room-64-64-8`` and ``maze-32-32-2`` to 1e-6).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from encomp._validate import as_float_array
from encomp.errors import GridError, InputError
from encomp.grid import GridSpec

from planners.types import GridPath, PlanStatus

__all__ = ["grid_optimal", "free_mask_from", "nearest_free_cell"]

_SQRT2 = math.sqrt(2.0)


@nb.njit(cache=True, inline="always")
def _heap_push(hk, hv, n, key, val):
    """Binary min-heap push (keys ``hk``, values ``hv``, size ``n``); returns the new size.

    The hole moves up instead of swapping pairs: the same layout as the swap version
    (tie order included, so searches expand in the same order)."""
    i = n
    while i > 0:
        p = (i - 1) >> 1
        if hk[p] <= key:
            break
        hk[i] = hk[p]
        hv[i] = hv[p]
        i = p
    hk[i] = key
    hv[i] = val
    return n + 1


@nb.njit(cache=True, inline="always")
def _heap_pop(hk, hv, n):
    """Binary min-heap pop: ``(key, value, new size)``; needs ``len(hk) > n - 1``.

    The last element sifts down from the root as in the textbook version (ties: the left
    child; stop when the element is <= the smaller child), with the child chosen by a
    select instead of a branch (a +inf sentinel in the freed slot stands for the missing
    right child): measured 2x faster in the grid search, where these branches mispredict."""
    key = hk[0]
    val = hv[0]
    n -= 1
    lk = hk[n]
    lv = hv[n]
    hk[n] = np.inf
    i = 0
    l = 1
    while l < n:
        c = l + (1 if hk[l + 1] < hk[l] else 0)
        kc = hk[c]
        if lk <= kc:
            break
        hk[i] = kc
        hv[i] = hv[c]
        i = c
        l = 2 * i + 1
    hk[i] = lk
    hv[i] = lv
    return key, val, n


@nb.njit(cache=True)
def _astar(free, cost, si, sj, gi, gj, lw, cw, hrate, use_h):
    """A* over 8-connected cells. Returns (g at the goal, cells (n, 2) start..goal, expanded).

    The grid is copied once into flat arrays with a blocked border (no bounds tests; one
    state byte: 0 blocked, 1 free, 2 closed). Neighbours, edge costs, heap keys and
    pushes are those of the plain 2-D version, in the same order, so ties break alike."""
    nx, ny = free.shape
    W = ny + 2
    P = (nx + 2) * W
    st = np.zeros(P, np.uint8)
    cz = np.zeros(P)
    for i in range(nx):
        b = (i + 1) * W + 1
        for j in range(ny):
            if free[i, j]:
                st[b + j] = 1
            cz[b + j] = cost[i, j]
    g = np.full(P, np.inf)
    parent = np.full(P, -1, dtype=np.int32)
    cap = 8 * nx * ny + 8
    hk = np.empty(cap)
    hv = np.empty(cap, dtype=np.int32)
    s = (si + 1) * W + sj + 1
    goal = (gi + 1) * W + gj + 1
    g[s] = 0.0
    n = _heap_push(hk, hv, 0, 0.0, s)
    expanded = 0
    # (1,0) (-1,0) (0,1) (0,-1) (1,1) (1,-1) (-1,1) (-1,-1)
    di = np.array([1, -1, 0, 0, 1, 1, -1, -1])
    dj = np.array([0, 0, 1, -1, 1, -1, 1, -1])
    off = di * W + dj
    sq2 = math.sqrt(2.0)
    while n > 0:
        _, u, n = _heap_pop(hk, hv, n)
        if st[u] == 2:
            continue
        st[u] = 2
        expanded += 1
        if u == goal:
            break
        ui = u // W - 1
        uj = u - (ui + 1) * W - 1
        cu = cz[u]
        gu = g[u]
        for k in range(8):
            v = u + off[k]
            if st[v] != 1:  # blocked, border or closed
                continue
            if k >= 4:
                if st[u + di[k] * W] == 0 or st[u + dj[k]] == 0:  # no corner cutting
                    continue
                step = sq2
            else:
                step = 1.0
            nd = gu + step * (lw + cw * 0.5 * (cu + cz[v]))
            if nd < g[v]:
                g[v] = nd
                parent[v] = u
                h = 0.0
                if use_h:
                    ai = abs(ui + di[k] - gi)
                    aj = abs(uj + dj[k] - gj)
                    h = hrate * (max(ai, aj) + (sq2 - 1.0) * min(ai, aj))
                n = _heap_push(hk, hv, n, nd + h, v)
    gg = g[goal]
    if not math.isfinite(gg):
        return gg, np.zeros((0, 2), dtype=np.int64), expanded
    m = 0
    v = goal
    while v >= 0:
        m += 1
        v = parent[v]
    out = np.empty((m, 2), dtype=np.int64)
    v = goal
    k = m - 1
    while v >= 0:
        out[k, 0] = v // W - 1
        out[k, 1] = v - (v // W) * W - 1
        k -= 1
        v = parent[v]
    return gg, out, expanded


def free_mask_from(cost: np.ndarray | None, shape: tuple[int, int],
                   free_mask: np.ndarray | None = None) -> np.ndarray:
    """Boolean free mask: finite cost and (if given) ``free_mask`` True."""
    free = np.ones(shape, dtype=bool)
    if cost is not None:
        free &= np.isfinite(cost)
    if free_mask is not None:
        free &= np.asarray(free_mask, dtype=bool)
    return free


def nearest_free_cell(free: np.ndarray, cell: np.ndarray, max_dist_cells: float | None = None) -> np.ndarray | None:
    """Nearest free cell (Euclidean, in cells) to ``cell``; ``None`` when none within ``max_dist_cells``."""
    i, j = int(cell[0]), int(cell[1])
    if free[i, j]:
        return np.array([i, j], dtype=np.int64)
    if not free.any():
        return None
    # Search a window first (cheap); fall back to the whole grid.
    r = 8 if max_dist_cells is None else int(math.ceil(max_dist_cells))
    while True:
        i0, i1 = max(0, i - r), min(free.shape[0], i + r + 1)
        j0, j1 = max(0, j - r), min(free.shape[1], j + r + 1)
        sub = free[i0:i1, j0:j1]
        if sub.any():
            ii, jj = np.nonzero(sub)
            d2 = (ii + i0 - i) ** 2 + (jj + j0 - j) ** 2
            k = int(np.argmin(d2))
            if d2[k] <= r * r or (i0 == 0 and j0 == 0 and i1 == free.shape[0] and j1 == free.shape[1]):
                if max_dist_cells is not None and d2[k] > max_dist_cells ** 2:
                    return None
                return np.array([ii[k] + i0, jj[k] + j0], dtype=np.int64)
        if max_dist_cells is not None and r >= max_dist_cells:
            return None
        if i0 == 0 and j0 == 0 and i1 == free.shape[0] and j1 == free.shape[1]:
            return None
        r *= 2


def _as_cell(name: str, value, grid: GridSpec | None, shape: tuple[int, int]) -> tuple[np.ndarray, bool]:
    a = as_float_array(name, value).ravel()
    if a.shape[0] < 2 or not np.all(np.isfinite(a[:2])):
        raise InputError(f"{name} must be a finite (x, y) point or (i, j) cell, got {value!r}")
    if grid is not None:
        cell = grid.world_to_cell(a[:2])
    else:
        if not np.all(a[:2] == np.round(a[:2])):
            raise InputError(f"{name} must be integer (i, j) cell indices when no grid is given, got {value!r}")
        cell = a[:2].astype(np.int64)
    inside = bool(0 <= cell[0] < shape[0] and 0 <= cell[1] < shape[1])
    return cell.astype(np.int64), inside


def grid_optimal(
    cost: np.ndarray | None,
    start,
    goal,
    *,
    grid: GridSpec | None = None,
    free_mask: np.ndarray | None = None,
    shape: tuple[int, int] | None = None,
    length_weight: float = 1.0,
    cost_weight: float = 1.0,
    snap: bool = True,
    max_snap_cells: float | None = None,
    heuristic: bool = True,
) -> GridPath:
    """Optimal 8-connected grid path from ``start`` to ``goal`` (rule in the module docstring).

    Args:
        cost: ``(nx, ny)`` non-negative per-cell cost (e.g. φ), indexed ``[i, j]``;
            ``inf``/NaN cells are blocked. ``None``: zero cost everywhere (then give
            ``shape``, ``grid`` or ``free_mask``).
        start, goal: world points ``(x, y)`` in m when ``grid`` is given, else integer
            cells ``(i, j)``.
        grid: the grid of ``cost``; lengths and costs are then in metres.
        free_mask: ``(nx, ny)`` bool, False = blocked (e.g. ``traversable == 1``
            after inflating obstacles by the robot radius).
        length_weight, cost_weight: weights of the objective (both >= 0, not both 0).
        snap: move a start/goal that lies in a blocked cell to the nearest free cell
            (status ``OK_SNAPPED``); with ``snap=False`` such queries return
            ``START_BLOCKED`` / ``GOAL_BLOCKED``.
        max_snap_cells: farthest snap distance in cells (``None``: unlimited).
        heuristic: A* with the admissible octile heuristic times
            ``length_weight + cost_weight · min(cost)``; False runs plain Dijkstra.

    Returns:
        :class:`GridPath`. Start or goal outside the grid, blocked without a free
        cell to snap to, or in different free components give a non-OK status.

    Raises:
        InputError: negative costs, negative or non-finite weights, malformed start/goal.
        GridError: ``cost``, ``grid`` and ``free_mask`` shapes that disagree.

    Example:
        >>> import numpy as np
        >>> r = grid_optimal(None, (0, 0), (3, 1), shape=(4, 4))
        >>> round(r.length, 6), r.status.value
        (3.414214, 'ok')
    """
    if cost is None:
        if shape is None:
            shape = grid.shape if grid is not None else (np.asarray(free_mask).shape if free_mask is not None else None)
        if shape is None:
            raise InputError("grid_optimal: give cost, or shape/grid/free_mask when cost is None")
        c = np.zeros(tuple(int(s) for s in shape), dtype=np.float64)
    else:
        c = as_float_array("cost", cost)
        if c.ndim != 2:
            raise InputError(f"grid_optimal: cost must be a 2-D (nx, ny) array, got shape {c.shape}")
    shape = c.shape
    if grid is not None and grid.shape != shape:
        raise GridError(f"grid_optimal: cost has shape {shape}, grid needs {grid.shape}")
    if free_mask is not None and np.asarray(free_mask).shape != shape:
        raise GridError(f"grid_optimal: free_mask has shape {np.asarray(free_mask).shape}, cost has {shape}")
    finite = np.isfinite(c)
    if np.any((c < 0) & finite):  # (no boolean gather: a pass less over the grid)
        raise InputError(f"grid_optimal: cost must be >= 0 where finite, min is {float(c[finite].min())!r}")
    for name, w in (("length_weight", length_weight), ("cost_weight", cost_weight)):
        if not (math.isfinite(w) and w >= 0):
            raise InputError(f"grid_optimal: {name} must be finite and >= 0, got {w!r}")
    if length_weight == 0 and cost_weight == 0:
        raise InputError("grid_optimal: length_weight and cost_weight are both 0")
    free = finite.copy()
    if free_mask is not None:
        free &= np.asarray(free_mask, dtype=bool)  # = free_mask_from(c, shape, free_mask)
    cz = np.where(finite, c, 0.0)

    scale = grid.resolution_m if grid is not None else 1.0
    s_cell, s_in = _as_cell("start", start, grid, shape)
    g_cell, g_in = _as_cell("goal", goal, grid, shape)
    empty = np.zeros((0, 2), dtype=np.int64)

    def fail(status: PlanStatus, s=s_cell, g=g_cell) -> GridPath:
        return GridPath(status, empty, np.zeros((0, 2)), math.inf, math.inf, 0, s, g)

    if not s_in:
        return fail(PlanStatus.START_OUTSIDE_MAP)
    if not g_in:
        return fail(PlanStatus.GOAL_OUTSIDE_MAP)
    snapped = False
    if not free[s_cell[0], s_cell[1]]:
        s_new = nearest_free_cell(free, s_cell, max_snap_cells) if snap else None
        if s_new is None:
            return fail(PlanStatus.START_BLOCKED)
        s_cell, snapped = s_new, True
    if not free[g_cell[0], g_cell[1]]:
        g_new = nearest_free_cell(free, g_cell, max_snap_cells) if snap else None
        if g_new is None:
            return fail(PlanStatus.GOAL_BLOCKED)
        g_cell, snapped = g_new, True

    # the same minimum as cz[free].min() without the gather (a min does not depend on the order)
    cmin = float(np.min(cz, where=free, initial=np.inf)) if free.any() else 0.0
    hrate = float(length_weight + cost_weight * cmin)
    g_goal, cells, expanded = _astar(free, cz, int(s_cell[0]), int(s_cell[1]), int(g_cell[0]), int(g_cell[1]),
                                     float(length_weight), float(cost_weight), hrate, bool(heuristic))
    if not math.isfinite(g_goal):
        return fail(PlanStatus.GOAL_UNREACHABLE, s_cell, g_cell)
    steps = np.abs(np.diff(cells, axis=0))
    n_diag = int(np.sum((steps[:, 0] == 1) & (steps[:, 1] == 1)))
    length_cells = (len(cells) - 1 - n_diag) + _SQRT2 * n_diag
    points = grid.cell_to_world(cells) if grid is not None else cells.astype(np.float64)
    return GridPath(
        PlanStatus.OK_SNAPPED if snapped else PlanStatus.OK,
        cells, points, float(g_goal) * scale, float(length_cells) * scale, int(expanded), s_cell, g_cell,
    )
