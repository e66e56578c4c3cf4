"""An OMPL-grown roadmap over the map, and numba searches on it (layer 3).

Why this route (measured when the planners were built):
OMPL's Python bindings ignore a ``stateCost`` override, PRM* with a Python
objective hangs, and Python callbacks dominate sampling planners. So OMPL's
PRM grows the roadmap in C++ (``growRoadmapPtc`` with the C++ all-valid
checker and k-nearest connection), drawing its milestones from a Python
``ValidStateSampler`` fed by a ``numpy.random.Generator`` (deterministic, and
only one callback per milestone). Validity and the φ objective are then
evaluated per edge in numba on the current cost field, so the roadmap is
reused across replans: a new φ or obstacle map only re-costs the edges.

Searches: Dijkstra on a CSR graph in numba; diversity by penalised
Dijkstra (edges near earlier candidates cost more).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from encomp.geometry import densify_kernel

from encomp.errors import InputError
from encomp.grid import GridSpec

from planners.costs import _seg_integral
from planners.grid_optimal import _heap_pop, _heap_push

__all__ = ["Roadmap", "grow_roadmap", "csr_adjacency"]


@dataclass(frozen=True)
class Roadmap:
    """Undirected roadmap in world coordinates.

    Attributes:
        grid: the grid whose bounds the roadmap spans.
        nodes: ``(n, 2)`` world xy of the milestones, m.
        edges: ``(E, 2)`` int64 node index pairs (``u < v``).
        indptr, nbr, eid: CSR adjacency (both directions) with the edge id per entry.
        build_ms: wall time of the OMPL growth and extraction, ms.
    """

    grid: GridSpec
    nodes: np.ndarray
    edges: np.ndarray
    indptr: np.ndarray
    nbr: np.ndarray
    eid: np.ndarray
    build_ms: float

    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[0])


def csr_adjacency(n: int, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSR adjacency of an undirected graph, the input of :func:`dijkstra_path` and
    :func:`dijkstra_path_h`: ``(indptr (n+1,), nbr (2E,), eid (2E,))`` int64, node ``u``'s
    neighbours ``nbr[indptr[u]:indptr[u+1]]`` with their edge ids. Each edge appears from both
    ends; within a node its entries keep the order of ``concatenate([edges[:, 0], edges[:, 1]])``
    (a stable sort by source, by a counting sort).

    Args:
        n: number of nodes; edges: ``(E, 2)`` node index pairs in ``[0, n)``.

    Raises:
        InputError: ``edges`` not ``(E, 2)`` or an index outside ``[0, n)``.
    """
    e = np.ascontiguousarray(edges, dtype=np.int64)
    if e.ndim != 2 or e.shape[1] != 2 or (e.size and (e.min() < 0 or e.max() >= n)):
        raise InputError(f"edges must be (E, 2) node indices in [0, {n}), got shape {e.shape}")
    return _csr_counting(int(n), e)


@nb.njit(cache=True)
def _csr_counting(n, edges):
    """:func:`csr_adjacency`'s kernel: a counting sort by source (stable)."""
    E = edges.shape[0]
    indptr = np.zeros(n + 1, dtype=np.int64)
    for k in range(E):
        indptr[edges[k, 0] + 1] += 1
        indptr[edges[k, 1] + 1] += 1
    for v in range(n):
        indptr[v + 1] += indptr[v]
    nxt = indptr[:n].copy()
    nbr = np.empty(2 * E, dtype=np.int64)
    eid = np.empty(2 * E, dtype=np.int64)
    # sources in the order of concatenate([edges[:, 0], edges[:, 1]]): stable within each node
    for side in range(2):
        for k in range(E):
            u = edges[k, side]
            q = nxt[u]
            nbr[q] = edges[k, 1 - side]
            eid[q] = k
            nxt[u] = q + 1
    return indptr, nbr, eid


@nb.njit(cache=True)
def dilate_square(mask, r):
    """``(nx, ny)`` bool: cells with a True cell of ``mask`` within the ``(2r+1)²`` square
    around them (clipped at the map edge; equals ``maximum_filter(mask, 2r+1) > 0``)."""
    nx, ny = mask.shape
    tmp = np.zeros((nx, ny), dtype=np.bool_)
    out = np.zeros((nx, ny), dtype=np.bool_)
    pre = np.zeros(max(nx, ny) + 1, dtype=np.int64)
    for i in range(nx):
        for j in range(ny):
            pre[j + 1] = pre[j] + (1 if mask[i, j] else 0)
        for j in range(ny):
            tmp[i, j] = pre[min(j + r, ny - 1) + 1] - pre[max(j - r, 0)] > 0
    # the column pass as running per-column counts advanced row by row (contiguous reads; the
    # same window counts, so the same cells)
    cnt = np.zeros(ny, dtype=np.int64)
    for i in range(min(r, nx)):
        for j in range(ny):
            cnt[j] += tmp[i, j]
    for i in range(nx):
        if i + r < nx:
            for j in range(ny):
                cnt[j] += tmp[i + r, j]
        if i - r - 1 >= 0:
            for j in range(ny):
                cnt[j] -= tmp[i - r - 1, j]
        for j in range(ny):
            out[i, j] = cnt[j] > 0
    return out


def grow_roadmap(grid: GridSpec, n_nodes: int, k_neighbors: int, rng: np.random.Generator,
                 free: np.ndarray | None = None, deadline_s: float | None = None,
                 weights: np.ndarray | None = None) -> Roadmap:
    """Grow a PRM roadmap with OMPL over ``grid``'s bounds.

    Args:
        grid: the map grid; the state space is its x/y bounds.
        n_nodes: milestones to add.
        k_neighbors: PRM's k-nearest connection (OMPL ``setMaxNearestNeighbors``).
        rng: source of the milestone positions.
        free: optional ``(nx, ny)`` bool; milestones are drawn uniformly inside free
            cells (obstacle cells waste no samples). The roadmap stays usable when
            the map changes: edges are re-checked per query.
        deadline_s: ``time.perf_counter()`` value after which growth stops early.
        weights: optional ``(nx, ny)`` non-negative per-cell sampling weights (overrides
            ``free``'s uniform choice); the position inside a cell is uniform.
    """
    import time

    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou

    t0 = time.perf_counter()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    res = grid.resolution_m
    if weights is not None and np.sum(weights) > 0:
        flat = np.asarray(weights, dtype=np.float64).ravel()
        cdf = np.cumsum(flat)
        cells = np.searchsorted(cdf, rng.random(n_nodes) * cdf[-1], side="right")
        cells = np.minimum(cells, flat.size - 1)
        ii, jj = np.unravel_index(cells, grid.shape)
        pts = np.stack([grid.x_min_m + (ii + rng.random(n_nodes)) * res,
                        grid.y_min_m + (jj + rng.random(n_nodes)) * res], axis=1)
    elif free is not None and np.any(free):
        ii, jj = np.nonzero(free)
        pick = rng.integers(0, len(ii), size=n_nodes)
        pts = np.stack([grid.x_min_m + (ii[pick] + rng.random(n_nodes)) * res,
                        grid.y_min_m + (jj[pick] + rng.random(n_nodes)) * res], axis=1)
    else:
        pts = np.stack([rng.uniform(grid.x_min_m, grid.x_max_m, n_nodes),
                        rng.uniform(grid.y_min_m, grid.y_max_m, n_nodes)], axis=1)
    # clamp inside the half-open upper bound
    pts[:, 0] = np.minimum(pts[:, 0], grid.x_max_m - 1e-9)
    pts[:, 1] = np.minimum(pts[:, 1], grid.y_max_m - 1e-9)
    xs = pts[:, 0].tolist()
    ys = pts[:, 1].tolist()
    counter = [0]

    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, grid.x_min_m)
    bounds.setHigh(0, grid.x_max_m)
    bounds.setLow(1, grid.y_min_m)
    bounds.setHigh(1, grid.y_max_m)
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(ob.AllValidStateValidityChecker(si))
    # every state is valid here (validity is re-checked per query in numba), so
    # interpolating along PRM's motions would only burn time
    si.setStateValidityCheckingResolution(0.5)

    class _Sampler(ob.ValidStateSampler):
        def sample(self, state):  # one Python callback per milestone
            k = counter[0]
            if k >= n_nodes:
                k = n_nodes - 1
            counter[0] += 1
            state[0] = xs[k]
            state[1] = ys[k]
            return True

        def sampleNear(self, state, near, distance):
            return self.sample(state)

    keep = []

    def alloc(si_):
        s = _Sampler(si_)
        keep.append(s)
        return s

    si.setValidStateSamplerAllocator(alloc)
    si.setup()
    prm = og.PRM(si)
    prm.setMaxNearestNeighbors(int(k_neighbors))
    pdef = ob.ProblemDefinition(si)
    prm.setProblemDefinition(pdef)
    prm.setup()
    if deadline_s is None:
        ptc = ob.PlannerTerminationCondition(lambda: counter[0] >= n_nodes)
    else:
        ptc = ob.PlannerTerminationCondition(lambda: counter[0] >= n_nodes or time.perf_counter() > deadline_s)
    prm.growRoadmapPtc(ptc)
    pd = ob.PlannerData(si)
    prm.getPlannerData(pd)
    n = pd.numVertices()
    nodes = np.empty((n, 2))
    us: list[int] = []
    vs: list[int] = []
    for k in range(n):
        s = pd.getVertex(k).getState()
        nodes[k, 0] = s[0]
        nodes[k, 1] = s[1]
        for v in pd.getEdges(k):
            if v > k:
                us.append(k)
                vs.append(v)
    edges = np.stack([np.asarray(us, dtype=np.int64), np.asarray(vs, dtype=np.int64)], axis=1) if us \
        else np.zeros((0, 2), dtype=np.int64)
    indptr, nbr, eid = csr_adjacency(n, edges)
    return Roadmap(grid, nodes, edges, indptr, nbr, eid, (time.perf_counter() - t0) * 1e3)


# ---------------------------------------------------------------- numba kernels
# (the binary heap is shared with the grid search: planners.grid_optimal)
@nb.njit(cache=True)
def dijkstra_path(indptr, nbr, eid, w, src, dst, nodes, h_rate):
    """Node sequence of the cheapest src->dst path under edge weights ``w`` (empty if none).

    A* with heuristic ``h_rate · |x_v - x_dst|`` (admissible when every edge costs at
    least ``h_rate`` per metre; ``h_rate = 0`` is plain Dijkstra).
    """
    return dijkstra_path_h(indptr, nbr, eid, w, src, dst, heuristic_to(nodes, dst, h_rate))


@nb.njit(cache=True)
def heuristic_to(nodes, dst, h_rate):
    """``(n,)`` A* heuristic ``h_rate · |x_v - x_dst|`` of every node (0 when ``h_rate <= 0``)."""
    n = nodes.shape[0]
    out = np.zeros(n)
    if h_rate > 0.0:
        gx = nodes[dst, 0]
        gy = nodes[dst, 1]
        for v in range(n):
            out[v] = h_rate * math.hypot(nodes[v, 0] - gx, nodes[v, 1] - gy)
    return out


@nb.njit(cache=True)
def dijkstra_path_h(indptr, nbr, eid, w, src, dst, hvec):
    """:func:`dijkstra_path` with the heuristic precomputed (:func:`heuristic_to`): the
    penalised searches of one query share it."""
    n = indptr.shape[0] - 1
    dist = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    done = np.zeros(n, dtype=np.bool_)
    cap = nbr.shape[0] + 8
    hk = np.empty(cap)
    hv = np.empty(cap, dtype=np.int64)
    dist[src] = 0.0
    h = _heap_push(hk, hv, 0, 0.0, src)
    while h > 0:
        _, u, h = _heap_pop(hk, hv, h)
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
                h = _heap_push(hk, hv, h, nd + hvec[v], v)
    if not math.isfinite(dist[dst]):
        return np.zeros(0, dtype=np.int64)
    m = 0
    v = dst
    while v >= 0:
        m += 1
        v = parent[v]
    out = np.empty(m, dtype=np.int64)
    v = dst
    k = m - 1
    while v >= 0:
        out[k] = v
        k -= 1
        v = parent[v]
    return out


@nb.njit(cache=True)
def _point_seg_d2(px, py, ax, ay, bx, by):
    dx = bx - ax
    dy = by - ay
    L2 = dx * dx + dy * dy
    t = 0.0
    if L2 > 0:
        t = ((px - ax) * dx + (py - ay) * dy) / L2
        if t < 0:
            t = 0.0
        elif t > 1:
            t = 1.0
    ex = ax + t * dx - px
    ey = ay + t * dy - py
    return ex * ex + ey * ey


@nb.njit(cache=True)
def penalise_near(nodes, edges, w_pen, path_pts, radius, factor, exempt_a, exempt_b):
    """Multiply ``w_pen`` of edges with both ends within ``radius`` of the polyline by ``factor``.

    Edges touching ``exempt_a``/``exempt_b`` (start and goal) are left alone, except
    the direct edge between them (else a free straight line would win every search).
    """
    n = nodes.shape[0]
    near = np.zeros(n, dtype=np.bool_)
    r2 = radius * radius
    # bounding box prefilter
    xmin = path_pts[:, 0].min() - radius
    xmax = path_pts[:, 0].max() + radius
    ymin = path_pts[:, 1].min() - radius
    ymax = path_pts[:, 1].max() + radius
    for u in range(n):
        px = nodes[u, 0]
        py = nodes[u, 1]
        if px < xmin or px > xmax or py < ymin or py > ymax:
            continue
        for k in range(path_pts.shape[0] - 1):
            if _point_seg_d2(px, py, path_pts[k, 0], path_pts[k, 1], path_pts[k + 1, 0], path_pts[k + 1, 1]) <= r2:
                near[u] = True
                break
    for e in range(edges.shape[0]):
        u = edges[e, 0]
        v = edges[e, 1]
        direct = (u == exempt_a and v == exempt_b) or (u == exempt_b and v == exempt_a)
        if not direct and (u == exempt_a or u == exempt_b or v == exempt_a or v == exempt_b):
            continue
        if near[u] and near[v]:
            w_pen[e] *= factor


@nb.njit(cache=True, nogil=True)
def shortcut(pts, rate, phi, x0, y0, res, window):
    """Greedy shortcutting: from each kept vertex jump to the farthest vertex within
    ``window`` whose straight segment is free and no costlier than the path between."""
    m = pts.shape[0]
    if m <= 2:
        return pts.copy()
    seg = np.empty(m - 1)
    for k in range(m - 1):
        seg[k] = _seg_integral(pts[k, 0], pts[k, 1], pts[k + 1, 0], pts[k + 1, 1], rate, phi, x0, y0, res)[0]
    keep = np.zeros(m, dtype=np.bool_)
    keep[0] = True
    i = 0
    while i < m - 1:
        best = i + 1
        acc = seg[i]
        for j in range(i + 2, min(m, i + window + 1)):
            acc += seg[j - 1]
            c = _seg_integral(pts[i, 0], pts[i, 1], pts[j, 0], pts[j, 1], rate, phi, x0, y0, res)[0]
            if math.isfinite(c) and c <= acc + 1e-12:
                best = j
        keep[best] = True
        i = best
    cnt = 0
    for k in range(m):
        if keep[k]:
            cnt += 1
    out = np.empty((cnt, 2))
    c = 0
    for k in range(m):
        if keep[k]:
            out[c, 0] = pts[k, 0]
            out[c, 1] = pts[k, 1]
            c += 1
    return out




@nb.njit(cache=True)
def hausdorff(a, b):
    """Symmetric discrete Hausdorff distance between point sets ``(n, 2)`` and ``(m, 2)``."""
    h = 0.0
    for s in range(2):
        p = a if s == 0 else b
        q = b if s == 0 else a
        for i in range(p.shape[0]):
            best = np.inf
            for j in range(q.shape[0]):
                dx = p[i, 0] - q[j, 0]
                dy = p[i, 1] - q[j, 1]
                d = dx * dx + dy * dy
                if d < best:
                    best = d
                    if best <= h:
                        break
            if best > h:
                h = best
    return math.sqrt(h)


def polyline_hausdorff(a: np.ndarray, b: np.ndarray, spacing_m: float = 0.5) -> float:
    """Hausdorff distance between two polylines, densified every ``spacing_m`` (m)."""
    return float(hausdorff(densify_kernel(np.ascontiguousarray(a, dtype=np.float64), spacing_m),
                           densify_kernel(np.ascontiguousarray(b, dtype=np.float64), spacing_m)))


@nb.njit(cache=True)
def hausdorff_below(a, b, thr):
    """Whether the symmetric discrete Hausdorff distance of ``a`` and ``b`` is < ``thr``.

    Stops at the first point farther than ``thr`` from the other set (the usual
    answer for distinct candidates), so it is much cheaper than :func:`hausdorff`.
    """
    t2 = thr * thr
    for s in range(2):
        p = a if s == 0 else b
        q = b if s == 0 else a
        for i in range(p.shape[0]):
            ok = False
            for j in range(q.shape[0]):
                dx = p[i, 0] - q[j, 0]
                dy = p[i, 1] - q[j, 1]
                if dx * dx + dy * dy < t2:
                    ok = True
                    break
            if not ok:
                return False
    return True


@nb.njit(cache=True)
def any_hausdorff_below(a, cat, offsets, thr):
    """Whether :func:`hausdorff_below` ``(a, b, thr)`` holds for any ``b`` of the point sets
    stacked in ``cat`` (``b_k = cat[offsets[k]:offsets[k + 1]]``): one call for all kept candidates."""
    for k in range(offsets.shape[0] - 1):
        if hausdorff_below(a, cat[offsets[k]:offsets[k + 1]], thr):
            return True
    return False


@nb.njit(cache=True)
def refine(pts, rate, phi, x0, y0, res, spacing, scales, passes):
    """Local refinement of a polyline: resample every ``spacing`` m, then coordinate
    descent moving each interior vertex by ``±scale`` along x, y and the diagonals
    when that lowers the cost of its two segments (and keeps them free).

    Start and end points are fixed. Returns the refined polyline (never costlier).
    """
    d = densify_kernel(pts, spacing)
    m = d.shape[0]
    if m <= 2:
        return d
    dirs = np.empty((8, 2))
    for q in range(8):
        dirs[q, 0] = math.cos(q * math.pi / 4)
        dirs[q, 1] = math.sin(q * math.pi / 4)
    seg = np.empty(m - 1)
    for k in range(m - 1):
        seg[k] = _seg_integral(d[k, 0], d[k, 1], d[k + 1, 0], d[k + 1, 1], rate, phi, x0, y0, res)[0]
    for s in range(scales.shape[0]):
        sc = scales[s]
        for _ in range(passes):
            improved = False
            for k in range(1, m - 1):
                cur = seg[k - 1] + seg[k]
                bx = d[k, 0]
                by = d[k, 1]
                best = cur
                ba = seg[k - 1]
                bb = seg[k]
                for q in range(8):
                    nx_ = d[k, 0] + sc * dirs[q, 0]
                    ny_ = d[k, 1] + sc * dirs[q, 1]
                    a = _seg_integral(d[k - 1, 0], d[k - 1, 1], nx_, ny_, rate, phi, x0, y0, res)[0]
                    if not math.isfinite(a) or a >= best:
                        continue
                    b = _seg_integral(nx_, ny_, d[k + 1, 0], d[k + 1, 1], rate, phi, x0, y0, res)[0]
                    if math.isfinite(b) and a + b < best - 1e-9:
                        best = a + b
                        bx = nx_
                        by = ny_
                        ba = a
                        bb = b
                if best < cur:
                    d[k, 0] = bx
                    d[k, 1] = by
                    seg[k - 1] = ba
                    seg[k] = bb
                    improved = True
            if not improved:
                break
    return d


@nb.njit(cache=True)
def corridor_mask(pts, nx, ny, x0, y0, res, radius):
    """``(nx, ny)`` bool: cells whose centre is within ``radius`` m of the polyline ``pts``."""
    out = np.zeros((nx, ny), dtype=np.bool_)
    r2 = radius * radius
    for k in range(pts.shape[0] - 1):
        ax = pts[k, 0]
        ay = pts[k, 1]
        bx = pts[k + 1, 0]
        by = pts[k + 1, 1]
        i0 = max(0, int(math.floor((min(ax, bx) - radius - x0) / res)))
        i1 = min(nx - 1, int(math.floor((max(ax, bx) + radius - x0) / res)))
        j0 = max(0, int(math.floor((min(ay, by) - radius - y0) / res)))
        j1 = min(ny - 1, int(math.floor((max(ay, by) + radius - y0) / res)))
        for i in range(i0, i1 + 1):
            cx = x0 + (i + 0.5) * res
            for j in range(j0, j1 + 1):
                if out[i, j]:
                    continue
                cy = y0 + (j + 0.5) * res
                if _point_seg_d2(cx, cy, ax, ay, bx, by) <= r2:
                    out[i, j] = True
    return out
