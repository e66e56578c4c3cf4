"""K diverse candidate paths over φ with an OMPL roadmap (layer 3).

``CandidateGenerator.generate`` returns up to ``K`` collision-free polylines
from the robot to the goal that minimise ``J = ∫ (length_weight +
phi_weight·φ) ds`` (:mod:`planners.costs`) and differ from one another:

1. the roadmap (:func:`planners.roadmap.grow_roadmap`, OMPL PRM) is grown once
   per grid and kept (warm replans reuse it; ``cold`` in the timings means it
   was grown in this call);
2. every edge is costed on the current φ / obstacle field in numba (blocked
   cells: obstacles inflated by the robot radius, infinite cost);
3. ``QUERY_NODES`` extra milestones are drawn in the cells the current φ leaves
   safe and joined to their nearest neighbours; start and goal are joined to
   their ``CONNECT_K`` nearest milestones;
4. penalised Dijkstra (A* with a Euclidean heuristic): after each search the
   edges within ``PENALTY_RADIUS_M`` of the path found are made
   ``PENALTY_FACTOR`` times dearer (``PENALTY_FACTOR**(1+n)`` after ``n``
   duplicates in a row), so later searches leave the corridors already taken;
5. each path is shortcut (greedy, on the true cost), checked on the inflated
   mask (exact cell traversal), and kept if its Hausdorff distance to every
   kept candidate is at least ``MIN_SEPARATION_M``;
6. the whole grid's 8-connected optimum (:func:`planners.grid_optimal`) is added
   as a candidate (it replaces the candidate in its corridor when cheaper): the
   sparse roadmap misses routes through clutter (measured on the forest
   scenario: the roadmap's cheapest candidate cost 653 where the grid optimum
   through the woods cost 318, and the robot turned back onto an exposed strip);
7. the ``REFINE_TOP`` cheapest are refined: the ``CORRIDOR_TOP`` cheapest are
   replaced by the grid-optimal path inside a ``CORRIDOR_RADIUS_M`` corridor
   around them (when cheaper), then vertices are moved locally while that lowers
   the cost (:func:`planners.roadmap.refine`).

Searches stop at ``k`` candidates, ``MAX_SEARCHES`` searches, or the time
budget (checked between searches and refinements; the first search always
runs). Candidates come back sorted by cost (cheapest first). The upper-case
module constants are the generator's tuned settings, each with its reason.

Why this route: measured on 200×200 synthetic fields and the shipped
scenarios (see ``encomp bench --stages planners`` and ``encomp plan``), an OMPL
PRM roadmap re-costed per query in numba beats repeated OMPL planning with
Python objectives by an order of magnitude in time (Python callbacks dominate,
OMPL's Python bindings ignore ``stateCost`` overrides, PRM* with a Python
objective hangs) and, with the per-query safe-cell milestones and the
refinement, matches or beats the 8-connected grid optimum's cost.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from encomp.geometry import densify_kernel
from scipy import ndimage
from scipy.spatial import cKDTree

from encomp._fastnp import nan_to_num  # np.nan_to_num, one pass
from encomp._validate import check_fields, positive, positive_int
from encomp.errors import ConfigError, GridError, InputError
from encomp.grid import GridSpec

from planners.costs import CostConfig, edge_costs, edge_costs_reusing, polyline_cost, rate_field
from planners.grid_optimal import grid_optimal, nearest_free_cell
from planners.roadmap import (Roadmap, csr_adjacency, dijkstra_path, dijkstra_path_h, grow_roadmap, hausdorff_below,
                              any_hausdorff_below, dilate_square, heuristic_to,
                              corridor_mask, penalise_near, refine, shortcut)
from planners.types import Candidate, PlanStatus

__all__ = ["CandidateConfig", "CandidateSet", "CandidateGenerator", "corridor_path"]


#: PRM k-nearest connection of the backbone and of the per-call milestones
ROADMAP_K = 10
#: milestones the start and the goal are joined to: a few more than ROADMAP_K, so a start beside
#: an obstacle, whose nearest milestones may lie behind it, still reaches the backbone
CONNECT_K = 12
#: cost multiplier of the edges near a path already found (> 1): each search pushes the next one
#: out of the corridors already taken
PENALTY_FACTOR = 1.5
#: what "near" means for that penalty, m: about the width of a passage between cover objects
PENALTY_RADIUS_M = 2.5
#: minimum Hausdorff distance between kept candidates, m: closer paths are the same route
MIN_SEPARATION_M = 1.0
#: cap on the penalised searches per call: three per candidate at the default k, since many
#: searches find a route already kept
MAX_SEARCHES = 48
#: vertices ahead the greedy shortcutting tries (longer windows cost more line integrals)
SHORTCUT_WINDOW = 8
#: local refinement (:func:`planners.roadmap.refine`) of the REFINE_TOP cheapest candidates (the
#: ones a ranking picks from): vertices every REFINE_SPACING_M m, moved by each of REFINE_SCALES_M
#: in turn (coarse to fine, m) while that lowers the cost, REFINE_PASSES times
REFINE_SPACING_M = 1.5
REFINE_SCALES_M = (1.0, 0.5, 0.25)
REFINE_PASSES = 2
REFINE_TOP = 4
#: that share of the backbone's milestones is drawn from free cells within OBSTACLE_BAND_M (m) of
#: an obstacle: covert routes hug cover, and uniform sampling starves the narrow gaps between objects
OBSTACLE_BAND_M = 2.0
OBSTACLE_BAND_SHARE = 0.4
#: per call, this many extra milestones in free cells with φ <= SAFE_PHI (half of them next to
#: exposed cells), joined to their ROADMAP_K nearest: φ changes every replan while the OMPL
#: roadmap is reused, and the safe regions (shadows behind cover) are often too thin for the
#: backbone's density
QUERY_NODES = 300
SAFE_PHI = 0.5
#: the CORRIDOR_TOP cheapest candidates are first replaced by the grid-optimal path inside a
#: corridor of CORRIDOR_RADIUS_M (m) around them, when cheaper: the roadmap chooses the route, the
#: corridor search follows the thin safe strips along it
CORRIDOR_TOP = 1
CORRIDOR_RADIUS_M = 8.0


@dataclass(frozen=True)
class CandidateConfig:
    """Frozen configuration of the candidate generator (defaults: 200×200 cells of 0.5 m).

    Attributes:
        k: number of candidates wanted, 1 … ``MAX_SEARCHES`` (the ranker chooses among them).
        time_budget_s: wall-time budget of one ``generate`` call, s (> 0).
        roadmap_nodes: OMPL PRM milestones of the reused backbone (more for larger maps).
        cost: the objective and robot footprint (:class:`CostConfig`).

    Raises:
        ConfigError: a field out of range (names the field and the value).
    """

    k: int = 16
    time_budget_s: float = 0.1
    roadmap_nodes: int = 400
    cost: CostConfig = field(default_factory=CostConfig)

    def __post_init__(self) -> None:
        check_fields(self, k=positive_int, time_budget_s=positive, roadmap_nodes=positive_int)
        if self.k > MAX_SEARCHES:
            raise ConfigError(f"CandidateConfig.k must be <= {MAX_SEARCHES} (the searches per call), got {self.k!r}")
        if not isinstance(self.cost, CostConfig):
            raise ConfigError(f"CandidateConfig.cost must be a CostConfig, got {type(self.cost).__name__}")


@dataclass(frozen=True)
class CandidateSet:
    """Result of :meth:`CandidateGenerator.generate`.

    Attributes:
        status: :class:`PlanStatus` (``OK``/``OK_SNAPPED`` when at least one candidate).
        candidates: cheapest first.
        start_used, goal_used: ``(2,)`` world points planned between (after snapping), m.
        cold: whether the roadmap was grown in this call.
        searches: penalised Dijkstra searches run.
        timings_ms: ``roadmap``, ``edges``, ``search``, ``refine`` and ``total`` wall times, ms.
        message: detail for non-OK statuses.
    """

    status: PlanStatus
    candidates: tuple[Candidate, ...]
    start_used: np.ndarray
    goal_used: np.ndarray
    cold: bool
    searches: int
    timings_ms: dict[str, float]
    message: str = ""


def _point(name: str, value) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64).ravel()
    if a.shape[0] < 2 or not np.all(np.isfinite(a[:2])):
        raise InputError(f"{name} must be a finite world point (x, y) in m, got {value!r}")
    return a[:2].copy()


def corridor_path(pts: np.ndarray, grid: GridSpec, rate: np.ndarray, phi: np.ndarray, free: np.ndarray,
                  radius_m: float, length_weight: float = 1.0) -> np.ndarray:
    """The grid-optimal path inside a corridor of ``radius_m`` around the polyline ``pts``,
    shortcut on the true cost, or ``pts`` itself (the same object) when that is not cheaper.

    The roadmap picks the route; this snaps it onto the thin safe strips the milestones
    missed. The search runs on the corridor's bounding box only, with start and goal as cells:
    the same free cells, costs, heuristic minimum and neighbour order as the search on the whole
    grid (:func:`planners.grid_optimal` with ``free_mask`` = corridor & free), so the same path,
    cell for cell.

    Args:
        pts: ``(N >= 2, 2)`` world polyline, m; its ends are the path's ends.
        grid: the grid of ``rate``, ``phi`` and ``free``.
        rate: ``(nx, ny)`` per-cell integrand ``length_weight + phi_weight·φ``
            (:func:`planners.costs.rate_field`; ``inf`` blocked); phi: ``(nx, ny)`` φ >= 0.
        free: ``(nx, ny)`` bool, ``isfinite(rate)``.
        radius_m: corridor half-width, m.
        length_weight: the objective's cost per metre (``CostConfig.length_weight``).

    Raises:
        InputError: ``pts`` not a finite ``(N >= 2, 2)`` array.
        GridError: ``rate``, ``phi`` or ``free`` not on ``grid``.
    """
    p = np.asarray(pts)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2 or not np.all(np.isfinite(p)):
        raise InputError(f"pts must be a finite (N >= 2, 2) polyline, got shape {p.shape}")
    for name, arr in (("rate", rate), ("phi", phi), ("free", free)):
        if np.shape(arr) != grid.shape:
            raise GridError(f"{name} has shape {np.shape(arr)}, grid needs {grid.shape}")
    mask = corridor_mask(pts, grid.nx, grid.ny, grid.x_min_m, grid.y_min_m, grid.resolution_m, radius_m)
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    sc, gc = grid.world_to_cell(pts[0]), grid.world_to_cell(pts[-1])
    if not len(rows):
        return pts
    i0, i1, j0, j1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    if not (i0 <= sc[0] < i1 and j0 <= sc[1] < j1 and i0 <= gc[0] < i1 and j0 <= gc[1] < j1):
        return pts  # start or goal off the corridor: not free (the whole-grid search fails too)
    sub = (slice(i0, i1), slice(j0, j1))
    fr = free[sub]
    r = grid_optimal(np.where(fr, (rate[sub] - length_weight), np.inf), (sc[0] - i0, sc[1] - j0),
                     (gc[0] - i0, gc[1] - j0), free_mask=mask[sub] & fr, length_weight=length_weight, snap=False)
    if not r.ok:
        return pts
    pm = grid.cell_to_world(r.cells + np.array([i0, j0]))
    q = np.vstack([pts[0], pm[1:-1], pts[-1]]) if len(pm) > 2 else pts
    q = shortcut(np.ascontiguousarray(q), rate, phi, grid.x_min_m, grid.y_min_m, grid.resolution_m, SHORTCUT_WINDOW)
    if polyline_cost(q, grid, rate, phi).cost < polyline_cost(pts, grid, rate, phi).cost:
        return q
    return pts


class CandidateGenerator:
    """Stateful generator: keeps the OMPL roadmap between calls (warm replans).

    Args:
        config: :class:`CandidateConfig`.
        rng: generator for the roadmap's milestones (a fresh ``default_rng(0)`` if omitted).

    Example:
        >>> import numpy as np
        >>> from encomp.grid import GridSpec
        >>> g = GridSpec(0.0, 0.0, 0.5, (60, 60))
        >>> gen = CandidateGenerator(CandidateConfig(k=4, roadmap_nodes=400))
        >>> cs = gen.generate(g, np.zeros(g.shape), np.zeros(g.shape, bool), (2.0, 2.0), (27.0, 27.0))
        >>> cs.status.value, len(cs.candidates) > 0
        ('ok', True)
    """

    def __init__(self, config: CandidateConfig | None = None, rng: np.random.Generator | None = None):
        self.config = config or CandidateConfig()
        if not isinstance(self.config, CandidateConfig):
            raise ConfigError(f"config must be a CandidateConfig, got {type(self.config).__name__}")
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.roadmap: Roadmap | None = None
        self._tree: cKDTree | None = None
        _warm_kernels()

    def _sample_weights(self, free: np.ndarray, grid: GridSpec) -> np.ndarray:
        """Per-cell milestone weights: uniform over free cells plus the obstacle band."""
        w = free.astype(np.float64)
        if not free.all():
            r = max(1, int(round(OBSTACLE_BAND_M / grid.resolution_m)))
            band = free & (ndimage.maximum_filter((~free).view(np.uint8), size=2 * r + 1) > 0)
            if band.any():
                share = OBSTACLE_BAND_SHARE
                w = (1.0 - share) * w / w.sum() + share * band / band.sum()
        return w

    def _grid_seed(self, grid: GridSpec, rate: np.ndarray, phi: np.ndarray, free: np.ndarray,
                   start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        """The whole grid's optimal path from ``start`` to ``goal`` (free cells), shortcut on
        the true cost; None when there is none or it is not collision-free."""
        cfg = self.config.cost
        r = grid_optimal(np.where(free, (rate - cfg.length_weight), np.inf), start, goal, grid=grid,
                         free_mask=free, length_weight=cfg.length_weight, snap=False)
        if not r.ok or len(r.points_m) < 2:
            return None
        q = np.vstack([start, r.points_m[1:-1], goal]) if len(r.points_m) > 2 else np.vstack([start, goal])
        q = shortcut(np.ascontiguousarray(q), rate, phi, grid.x_min_m, grid.y_min_m, grid.resolution_m,
                     SHORTCUT_WINDOW)
        if not polyline_cost(q, grid, rate, phi).collision_free:
            return None
        return q

    def _query_nodes(self, free: np.ndarray, phi: np.ndarray, grid: GridSpec) -> np.ndarray:
        """``(QUERY_NODES, 2)`` world points in free cells with φ <= ``SAFE_PHI`` (any free
        cell when none is that safe)."""
        safe = free & (phi <= SAFE_PHI)
        if not safe.any():
            safe = free  # everything exposed: densify the free space instead
        if not safe.any():
            return np.zeros((0, 2))
        # half uniform over the safe cells, half on the safe side of the φ edge
        # (within OBSTACLE_BAND_M of an exposed free cell): thin shadows are all edge
        m = QUERY_NODES
        idx = np.flatnonzero(safe)
        exposed = free & ~safe
        n_edge = 0
        if exposed.any():
            r = max(1, int(round(OBSTACLE_BAND_M / grid.resolution_m)))
            near = dilate_square(exposed, r)
            edge_idx = np.flatnonzero(safe & near)
            if len(edge_idx):
                n_edge = m // 2
        cells = idx[self.rng.integers(0, len(idx), size=m - n_edge)]
        if n_edge:
            cells = np.concatenate([cells, edge_idx[self.rng.integers(0, len(edge_idx), size=n_edge)]])
        ii, jj = np.unravel_index(cells, grid.shape)
        res = grid.resolution_m
        return np.stack([grid.x_min_m + (ii + self.rng.random(m)) * res,
                         grid.y_min_m + (jj + self.rng.random(m)) * res], axis=1)

    def reset(self) -> None:
        """Forget the roadmap (the next call grows a new one)."""
        self.roadmap = None
        self._tree = None
        self._edge_memo = None

    def _backbone_costs(self, rm: Roadmap, rate: np.ndarray, phi_f: np.ndarray, x0: float, y0: float,
                        res: float) -> np.ndarray:
        """Edge costs of the kept roadmap on this field; edges whose cells did not change since
        the previous call keep their cost (exact: :func:`planners.costs.edge_costs_reusing`)."""
        if not len(rm.edges):
            return np.zeros(0)
        prev = getattr(self, "_edge_memo", None)
        rate = np.ascontiguousarray(rate, dtype=np.float64)
        phi_f = np.ascontiguousarray(phi_f, dtype=np.float64)
        if prev is not None and prev[0] is rm and prev[1].shape == rate.shape and prev[4] == (x0, y0, res):
            w = edge_costs_reusing(rm.nodes, rm.edges, rate, phi_f, x0, y0, res, prev[1], prev[2], prev[3])
        else:
            w = edge_costs(rm.nodes, rm.edges, rate, phi_f, x0, y0, res)
        # rate and phi_f uncopied: generate() makes them afresh each call and never writes to them
        self._edge_memo = (rm, rate, phi_f, w.copy(), (x0, y0, res))
        return w

    def generate(self, grid: GridSpec, phi: np.ndarray | None, blocked: np.ndarray, start_xy, goal_xy,
                 time_budget_s: float | None = None) -> CandidateSet:
        """Up to ``k`` diverse candidates from ``start_xy`` to ``goal_xy``.

        Args:
            grid: grid of ``phi`` and ``blocked``.
            phi: ``(nx, ny)`` φ >= 0 (NaN: ``cost.unknown_phi``; ``inf``: blocked); ``None``: 0.
            blocked: ``(nx, ny)`` bool, obstacles already inflated by the robot radius
                (:func:`planners.costs.inflate_blocked`).
            start_xy, goal_xy: world points, m. A start in a blocked cell escapes to the
                nearest free cell centre (the candidate starts at the robot, then that
                point); a goal in a blocked cell is replaced by the nearest free cell
                centre (status ``OK_SNAPPED``; ``goal_used`` says where).
            time_budget_s: overrides ``config.time_budget_s`` for this call (>= 0;
                0 returns ``NO_CANDIDATES_IN_BUDGET`` at once).
        """
        cfg = self.config
        t0 = time.perf_counter()
        budget = cfg.time_budget_s if time_budget_s is None else float(time_budget_s)
        if not (budget >= 0 and math.isfinite(budget)):
            raise InputError(f"time_budget_s must be finite and >= 0, got {time_budget_s!r}")
        deadline = t0 + budget
        start = _point("start_xy", start_xy)
        goal = _point("goal_xy", goal_xy)
        blocked = np.asarray(blocked, dtype=bool)
        if blocked.shape != grid.shape:
            raise GridError(f"blocked has shape {blocked.shape}, grid needs {grid.shape}")
        rate = rate_field(phi, blocked, cfg.cost)
        phi_f = np.zeros(grid.shape) if phi is None else nan_to_num(
            np.asarray(phi, dtype=np.float64), nan=cfg.cost.unknown_phi, posinf=0.0)
        timings: dict[str, float] = {}

        def done(status, cands=(), s=start, g=goal, msg="", cold=False, searches=0):
            timings["total"] = (time.perf_counter() - t0) * 1e3
            return CandidateSet(status, tuple(cands), s, g, cold, searches, timings, msg)

        if not grid.contains(start):
            return done(PlanStatus.START_OUTSIDE_MAP, msg=f"start_xy {start.tolist()} is outside the map {grid.extent_m}")
        if not grid.contains(goal):
            return done(PlanStatus.GOAL_OUTSIDE_MAP, msg=f"goal_xy {goal.tolist()} is outside the map {grid.extent_m}")
        if budget <= 0:
            return done(PlanStatus.NO_CANDIDATES_IN_BUDGET, msg=f"time_budget_s={budget!r}")
        free = np.isfinite(rate)
        snapped = False
        s_use, g_use = start.copy(), goal.copy()
        sc = grid.world_to_cell(start)
        if not free[sc[0], sc[1]]:
            c = nearest_free_cell(free, sc)
            if c is None:
                return done(PlanStatus.START_BLOCKED, msg=f"no free cell near start_xy {start.tolist()}")
            s_use, snapped = grid.cell_to_world(c), True
        gc = grid.world_to_cell(goal)
        if not free[gc[0], gc[1]]:
            c = nearest_free_cell(free, gc)
            if c is None:
                return done(PlanStatus.GOAL_BLOCKED, msg=f"no free cell near goal_xy {goal.tolist()}")
            g_use, snapped = grid.cell_to_world(c), True

        # 1. roadmap (cold: grown now, warm: reused)
        cold = self.roadmap is None or not self.roadmap.grid.same_as(grid)
        ta = time.perf_counter()
        if cold:
            # growth may use at most half the budget; searches need the rest
            self.roadmap = grow_roadmap(grid, cfg.roadmap_nodes, ROADMAP_K, self.rng, free=free,
                                        deadline_s=t0 + 0.5 * budget, weights=self._sample_weights(free, grid))
            self._tree = cKDTree(self.roadmap.nodes) if self.roadmap.n_nodes else None
        rm = self.roadmap
        timings["roadmap"] = (time.perf_counter() - ta) * 1e3
        if cold and rm.n_nodes < cfg.roadmap_nodes:
            # growth was cut by the budget: use it now, grow a full one next call
            self.roadmap = None

        # 2. edge costs on the current field, 3. join start and goal
        tb = time.perf_counter()
        x0, y0, res = grid.x_min_m, grid.y_min_m, grid.resolution_m
        w = self._backbone_costs(rm, rate, phi_f, x0, y0, res)
        n0 = rm.n_nodes
        # per-query milestones in the cells φ leaves safe (shadows behind cover are
        # often thin); the OMPL roadmap stays the reusable backbone
        aug = self._query_nodes(free, phi_f, grid)
        n = n0 + len(aug)
        base = np.vstack([rm.nodes, aug]) if len(aug) else rm.nodes
        tree = cKDTree(base) if len(aug) else self._tree
        si, gi = n, n + 1
        extra_u: list[np.ndarray] = []
        extra_v: list[np.ndarray] = []
        if len(aug) and n > 1:
            kk = min(ROADMAP_K + 1, n)
            _, nn = tree.query(aug, k=kk)
            nn = np.atleast_2d(nn)
            src = np.repeat(np.arange(n0, n), nn.shape[1])
            dst = nn.ravel()
            keep = src != dst
            extra_u.append(src[keep])
            extra_v.append(dst[keep])
        kq = min(CONNECT_K, n)
        for idx, p in ((si, s_use), (gi, g_use)):
            if kq > 0 and tree is not None:
                _, nn = tree.query(p, k=kq)
                nn = np.atleast_1d(nn).astype(np.int64)
                extra_u.append(nn)
                extra_v.append(np.full(len(nn), idx, dtype=np.int64))
        extra_u.append(np.array([si]))
        extra_v.append(np.array([gi]))
        nodes2 = np.vstack([base, s_use[None], g_use[None]])
        eu = np.concatenate(extra_u).astype(np.int64)
        ev = np.concatenate(extra_v).astype(np.int64)
        # duplicate pairs (a query node among its neighbour's neighbours) are harmless
        extra = np.stack([np.minimum(eu, ev), np.maximum(eu, ev)], axis=1)
        w_extra = edge_costs(nodes2, extra, rate, phi_f, x0, y0, res)
        edges2 = np.vstack([rm.edges, extra])
        w2 = np.concatenate([w, w_extra])
        indptr, nbr, eid = csr_adjacency(n + 2, edges2)
        timings["edges"] = (time.perf_counter() - tb) * 1e3

        # 4-5. penalised Dijkstra, shortcut, validate, dedupe
        tc = time.perf_counter()
        pen = w2.copy()
        kept: list[Candidate] = []
        dense: list[np.ndarray] = []
        searches = 0
        dup = 0
        scales = np.asarray(REFINE_SCALES_M, dtype=np.float64)
        escaped = not np.allclose(s_use, start)
        first_failed = False
        hvec = heuristic_to(nodes2, gi, cfg.cost.length_weight)
        while len(kept) < cfg.k and searches < MAX_SEARCHES:
            if searches > 0 and time.perf_counter() > deadline:
                break
            path = dijkstra_path_h(indptr, nbr, eid, pen, si, gi, hvec)
            searches += 1
            if path.shape[0] == 0:
                first_failed = searches == 1
                break
            raw = nodes2[path]
            pts = shortcut(np.ascontiguousarray(raw), rate, phi_f, x0, y0, res, SHORTCUT_WINDOW)
            # a path found again gets a stronger push out of its corridor
            penalise_near(nodes2, edges2, pen, raw, PENALTY_RADIUS_M, PENALTY_FACTOR ** (1 + dup), si, gi)
            d = densify_kernel(pts, 1.0)
            if dense and any_hausdorff_below(d, dense_cat, dense_off, MIN_SEPARATION_M):
                dup += 1
                continue
            dup = 0
            pc = polyline_cost(pts, grid, rate, phi_f)
            if not pc.collision_free:
                continue
            length = pc.length_m
            if escaped:
                # escape segment out of the obstacle the robot stands in
                pts = np.vstack([start[None], pts])
                length += float(np.hypot(*(s_use - start)))
            dense.append(d)
            dense_cat = np.concatenate(dense)
            dense_off = np.cumsum([0] + [len(x) for x in dense]).astype(np.int64)
            kept.append(Candidate(pts, pc.cost, pc.phi_cost, length, True))
        # 6. the whole grid's optimum as one more candidate
        seed = self._grid_seed(grid, rate, phi_f, free, s_use, g_use)
        if seed is not None:
            pc = polyline_cost(seed, grid, rate, phi_f)
            if escaped:
                seed = np.vstack([start[None], seed])
            cand = Candidate(seed, pc.cost, pc.phi_cost, pc.length_m + float(np.hypot(*(s_use - start))), True)
            d = densify_kernel(seed[1:] if escaped else seed, 1.0)
            near = [n_ for n_, o in enumerate(dense) if hausdorff_below(d, o, MIN_SEPARATION_M)]
            if near:  # the roadmap found this corridor: keep the cheaper of the two
                if cand.cost < kept[near[0]].cost:
                    kept[near[0]], dense[near[0]] = cand, d
            else:
                kept.append(cand)
                dense.append(d)
                if len(kept) > cfg.k:  # drop the dearest roadmap candidate
                    worst = max(range(len(kept) - 1), key=lambda n_: kept[n_].cost)
                    del kept[worst], dense[worst]
        timings["search"] = (time.perf_counter() - tc) * 1e3
        # 7. local refinement of the cheapest few (the ones a cost ranking picks)
        td = time.perf_counter()
        kept.sort(key=lambda c: c.cost)
        for n_ref in range(min(REFINE_TOP, len(kept))):
            if n_ref > 0 and time.perf_counter() > deadline:
                break
            c = kept[n_ref]
            body = np.ascontiguousarray(c.points_m[1:] if escaped else c.points_m)
            if n_ref < CORRIDOR_TOP:
                body = corridor_path(body, grid, rate, phi_f, free, CORRIDOR_RADIUS_M, cfg.cost.length_weight)
            pts = refine(body, rate, phi_f, x0, y0, res, REFINE_SPACING_M, scales, REFINE_PASSES)
            pts = shortcut(pts, rate, phi_f, x0, y0, res, SHORTCUT_WINDOW)
            pc = polyline_cost(pts, grid, rate, phi_f)
            if pc.collision_free and pc.cost <= c.cost:
                length = pc.length_m
                if escaped:
                    pts = np.vstack([start[None], pts])
                    length += float(np.hypot(*(s_use - start)))
                kept[n_ref] = Candidate(pts, pc.cost, pc.phi_cost, length, True)
        kept.sort(key=lambda c: c.cost)
        timings["refine"] = (time.perf_counter() - td) * 1e3
        if kept:
            return done(PlanStatus.OK_SNAPPED if snapped else PlanStatus.OK, kept, s_use, g_use, cold=cold,
                        searches=searches)
        if first_failed and _disconnected(free, grid.world_to_cell(s_use), grid.world_to_cell(g_use)):
            return done(PlanStatus.GOAL_UNREACHABLE, (), s_use, g_use,
                        msg="start and goal lie in different free regions", cold=cold, searches=searches)
        return done(PlanStatus.NO_CANDIDATES_IN_BUDGET, (), s_use, g_use, cold=cold, searches=searches,
                    msg=f"no collision-free candidate after {searches} searches in {budget:.3f} s")


_WARM = [False]


def _warm_kernels() -> None:
    """Run every numba kernel once on a tiny problem, so that loading the compiled
    code (hundreds of ms) is not charged to the first call's time budget."""
    if _WARM[0]:
        return
    g = GridSpec(0.0, 0.0, 1.0, (4, 4))
    rate = np.ones(g.shape)
    phi = np.zeros(g.shape)
    nodes = np.array([[0.5, 0.5], [2.5, 0.5], [2.5, 2.5]])
    edges = np.array([[0, 1], [1, 2], [0, 2]], dtype=np.int64)
    w = edge_costs(nodes, edges, rate, phi, 0.0, 0.0, 1.0)
    edge_costs_reusing(nodes, edges, rate, phi, 0.0, 0.0, 1.0, rate, phi, w)
    indptr, nbr, eid = csr_adjacency(3, edges)
    path = dijkstra_path(indptr, nbr, eid, w.copy(), 0, 2, nodes, 1.0)
    dijkstra_path_h(indptr, nbr, eid, w.copy(), 0, 2, heuristic_to(nodes, 2, 1.0))
    pts = np.ascontiguousarray(nodes[path])
    shortcut(pts, rate, phi, 0.0, 0.0, 1.0, 4)
    penalise_near(nodes, edges, w, pts, 1.0, 2.0, 0, 2)
    polyline_cost(pts, g, rate, phi)
    d = densify_kernel(pts, 1.0)
    hausdorff_below(d, d, 1.0)
    any_hausdorff_below(d, d, np.array([0, len(d)], dtype=np.int64), 1.0)
    refine(pts, rate, phi, 0.0, 0.0, 1.0, 1.0, np.array([0.5]), 1)
    corridor_mask(pts, 4, 4, 0.0, 0.0, 1.0, 1.0)
    dilate_square(np.zeros((4, 4), dtype=bool), 1)
    grid_optimal(np.zeros((3, 3)), (0, 0), (2, 2))
    _WARM[0] = True


def _disconnected(free: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    """True when cells ``a`` and ``b`` are in different 8-connected free components."""
    lab, _ = ndimage.label(free, structure=np.ones((3, 3), dtype=int))
    return lab[a[0], a[1]] != lab[b[0], b[1]] or lab[a[0], a[1]] == 0
