"""Planner registry: one interface, several planners (layer 3).

Every planner is built by ``get(name, config)`` and answers
``plan(maps, start, goal_xy, *, time_budget_s=None, ranker=None) -> PlannerResult``.

Registered here:

``shortest``
    grid-optimal path length only (obstacles inflated by the robot radius).
``cover-only``
    the paper's "EnCoMP w/o ATAVE": cover and height maps only, no threat
    model. Grid-optimal on ``length_weight + COVER_ONLY_COVER_WEIGHT·(1 − S) +
    COVER_ONLY_HEIGHT_WEIGHT·ĥ`` where ``S`` is the ``shelter`` layer (``cover`` when the
    map has no shelter layer) and ``ĥ`` the height normalised to [0, 1] over the
    map (the paper: "highest cover density and lowest elevation").
``phi-grid``
    grid-optimal on ATAVE's φ: ``∫ (length_weight + phi_weight·φ) ds``.
``encomp``
    K OMPL-roadmap candidates on the same objective
    (:mod:`planners.candidates`), ranked by a :class:`Ranker` (the CQL critic)
    when one is given, else by the objective (cheapest first).

Map layers used: ``traversable`` (required: 1 free, 0 obstacle, NaN unknown
-> free, ``UNKNOWN_TRAVERSABLE_FREE``), ``phi`` (required by ``phi-grid``
and ``encomp``), ``shelter``/``cover`` and ``height`` (``cover-only``).
Candidate ``cost``/``phi_cost`` are always evaluated on the map's φ layer
(zero where the map has none) with the planner's :class:`CostConfig`, so
paths of different planners compare directly.

Add a planner with ``register(name, factory)`` where ``factory(config) ->
planner``; the contract test (tests/planners/test_registry_contract.py) runs
over every registered name.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence, runtime_checkable

import numpy as np

from encomp._fastnp import nan_to_num  # np.nan_to_num, one pass
from encomp.errors import ConfigError, InputError
from encomp.geometry import Pose2
from encomp.maps import MultiMap

from planners.candidates import CandidateConfig, CandidateGenerator
from planners.costs import CostConfig, PathCost, inflate_blocked, polyline_cost, rate_field
from planners.grid_optimal import grid_optimal
from planners.types import Candidate, PlannerResult, PlanStatus

__all__ = [
    "PlannerConfig", "RankState", "Ranker", "rank_scores", "Planner", "register", "get", "names", "path_costs",
    "ShortestPlanner", "CoverOnlyPlanner", "PhiGridPlanner", "EncompPlanner",
]


#: ``cover-only`` cell cost per unit of missing shelter and per unit of normalised height: the
#: paper names the baseline's two criteria ("highest cover density and lowest elevation") but not
#: their weights; cover counts five times as much as height, so the baseline is about cover
COVER_ONLY_COVER_WEIGHT = 5.0
COVER_ONLY_HEIGHT_WEIGHT = 1.0
#: cells whose ``traversable`` is NaN (not observed yet) count as free: the robot must plan beyond
#: what it has seen; their φ is priced by ``CostConfig.unknown_phi``
UNKNOWN_TRAVERSABLE_FREE = True


@dataclass(frozen=True)
class PlannerConfig:
    """Frozen configuration shared by the registered planners.

    Attributes:
        candidates: candidate generator settings; ``candidates.cost`` is the
            objective and robot footprint every planner uses.
        seed: seed of the roadmap's milestones (planner construction is an entry point).

    Raises:
        ConfigError: ``candidates`` not a :class:`CandidateConfig`, ``seed`` not an int.
    """

    candidates: CandidateConfig = field(default_factory=CandidateConfig)
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.candidates, CandidateConfig):
            raise ConfigError(f"PlannerConfig.candidates must be a CandidateConfig, got "
                              f"{type(self.candidates).__name__}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ConfigError(f"PlannerConfig.seed must be an int, got {self.seed!r}")

    @property
    def cost(self) -> CostConfig:
        return self.candidates.cost


@dataclass(frozen=True)
class RankState:
    """What a ranker sees: the maps, the robot pose and the goal (world frame, m)."""

    maps: MultiMap
    pose: Pose2
    goal_xy: np.ndarray


@runtime_checkable
class Ranker(Protocol):
    """Scores candidates; the learning side's CQL critic implements this.

    ``rank(state, candidates)`` returns ``(len(candidates),)`` float scores,
    higher is better (the critic's conservative value ``min(Q1, Q2)``).
    """

    def rank(self, state: RankState, candidates: Sequence[Candidate]) -> np.ndarray: ...


def rank_scores(ranker, maps: MultiMap, pose: Pose2, goal_xy: np.ndarray,
                candidates: Sequence[Candidate]) -> np.ndarray:
    """Scores (higher is better) of ``candidates`` from a ranker.

    Accepts a :class:`Ranker` (``rank(RankState, candidates) -> scores``) or the
    learning side's critic (``observe(maps, pose, goal_xy) -> state`` and
    ``rank(state, paths) -> Ranking`` with ``q_min``): the critic gets the
    candidate polylines and its ``q_min`` are the scores.
    """
    if hasattr(ranker, "observe"):
        state = ranker.observe(maps, pose, goal_xy)
        out = ranker.rank(state, [c.points_m for c in candidates])
    else:
        out = ranker.rank(RankState(maps, pose, np.asarray(goal_xy, dtype=np.float64)), candidates)
    if hasattr(out, "q_min"):
        out = out.q_min
    scores = np.asarray(out, dtype=np.float64).ravel()
    if scores.shape != (len(candidates),) or not np.all(np.isfinite(scores)):
        raise InputError(f"ranker.rank must return {len(candidates)} finite scores, got shape {scores.shape}")
    return scores


class Planner(Protocol):
    name: str
    config: PlannerConfig

    def plan(self, maps: MultiMap, start: Pose2, goal_xy, *, time_budget_s: float | None = None,
             ranker: Ranker | None = None) -> PlannerResult: ...


# ------------------------------------------------------------------ registry
_REGISTRY: dict[str, Callable[[PlannerConfig], Planner]] = {}


def register(name: str, factory: Callable[[PlannerConfig], Planner], *, overwrite: bool = False) -> None:
    """Register ``factory(config) -> planner`` under ``name``."""
    if not isinstance(name, str) or not name:
        raise InputError(f"planner name must be a non-empty string, got {name!r}")
    if name in _REGISTRY and not overwrite:
        raise InputError(f"planner '{name}' is already registered (pass overwrite=True)")
    _REGISTRY[name] = factory


def get(name: str, config: PlannerConfig | None = None) -> Planner:
    """A new planner instance (planners keep state, e.g. the roadmap, between calls)."""
    if name not in _REGISTRY:
        raise InputError(f"unknown planner '{name}' (registered: {', '.join(sorted(_REGISTRY))})")
    cfg = config if config is not None else PlannerConfig()
    if not isinstance(cfg, PlannerConfig):
        raise ConfigError(f"config must be a PlannerConfig, got {type(cfg).__name__}")
    return _REGISTRY[name](cfg)


def names() -> list[str]:
    """Registered planner names, in registration order."""
    return [*_REGISTRY]


list = names  # noqa: A001  (the registry's list(); the builtin is not used below)


# ------------------------------------------------------------------ shared functions
@dataclass(frozen=True)
class _Prepared:
    maps: MultiMap
    start: np.ndarray
    goal: np.ndarray
    blocked: np.ndarray
    phi: np.ndarray      # NaN filled, +inf -> 0 (blocked separately)
    rate: np.ndarray     # length_weight + phi_weight·φ, inf blocked


def _as_pose(start) -> Pose2:
    if isinstance(start, Pose2):
        return start
    try:
        return Pose2.from_array(start)
    except InputError as exc:
        raise InputError(f"start must be a Pose2 or (x, y[, yaw]), got {start!r}: {exc}") from None


def _goal(goal_xy) -> np.ndarray:
    try:
        g = np.asarray(goal_xy, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise InputError(f"goal_xy must be a finite (x, y) in m, got {goal_xy!r}") from None
    if g.shape != (2,) or not np.all(np.isfinite(g)):
        raise InputError(f"goal_xy must be a finite (x, y) in m, got {goal_xy!r}")
    return g


def _prepare(maps: MultiMap, start, goal_xy, cost: CostConfig, need_phi: bool) -> _Prepared:
    if not isinstance(maps, MultiMap):
        raise InputError(f"maps must be a MultiMap, got {type(maps).__name__}")
    if "traversable" not in maps:
        raise InputError(f"maps has no layer 'traversable' (has: {sorted(maps.layers)})")
    if need_phi and "phi" not in maps:
        raise InputError(f"maps has no layer 'phi' (has: {sorted(maps.layers)}); run ATAVE first")
    pose = _as_pose(start)
    goal = _goal(goal_xy)
    trav = np.asarray(maps["traversable"], dtype=np.float64)
    obstacle = np.where(np.isnan(trav), not UNKNOWN_TRAVERSABLE_FREE, trav < 0.5)
    blocked = inflate_blocked(obstacle, maps.grid.resolution_m, cost.robot_radius_m)
    phi_raw = maps.get("phi")
    rate = rate_field(phi_raw, blocked, cost)
    if phi_raw is None:
        phi = np.zeros(maps.grid.shape)
    else:
        phi = nan_to_num(np.asarray(phi_raw, dtype=np.float64), nan=cost.unknown_phi, posinf=0.0)
    return _Prepared(maps, pose.xy, goal, blocked, phi, rate)


def path_costs(maps: MultiMap, paths_xy_m, cost: CostConfig = CostConfig()) -> list[PathCost]:
    """The objective of each world polyline ``(N, 2)`` in ``paths_xy_m`` on ``maps`` (``phi``
    and ``traversable``), evaluated exactly as the planners score their candidates
    (:class:`~planners.costs.PathCost` each; ``cost`` is ``inf`` where a path crosses a blocked
    cell). The blocked mask and rate field are built once for all paths. Used to compare the
    path being tracked with a fresh plan."""
    pts = [np.asarray(q, dtype=np.float64) for q in paths_xy_m]
    for k, q in enumerate(pts):
        if q.ndim != 2 or q.shape[1] != 2 or len(q) == 0 or not np.all(np.isfinite(q)):
            raise InputError(f"paths_xy_m[{k}] must be a finite (N>=1, 2) array, got shape {q.shape}")
    if not pts:
        return []
    p = _prepare(maps, Pose2(float(pts[0][0, 0]), float(pts[0][0, 1]), 0.0), pts[0][-1], cost,
                 need_phi="phi" in maps)
    return [polyline_cost(q, maps.grid, p.rate, p.phi) for q in pts]


def _fail(name: str, status: PlanStatus, p: _Prepared | None, start, goal, t0: float, msg: str) -> PlannerResult:
    s = p.start if p is not None else np.asarray(start, dtype=float)[:2]
    g = p.goal if p is not None else np.asarray(goal, dtype=float)[:2]
    return PlannerResult(name, status, np.zeros((0, 2)), (), np.zeros(0), -1, s, g,
                         {"total": (time.perf_counter() - t0) * 1e3}, msg)


def _check_budget(time_budget_s) -> float | None:
    if time_budget_s is None:
        return None
    try:
        b = float(time_budget_s) if np.ndim(time_budget_s) == 0 and not isinstance(time_budget_s, str) else math.nan
    except (TypeError, ValueError):
        b = math.nan
    if not (math.isfinite(b) and b >= 0):
        raise InputError(f"time_budget_s must be finite and >= 0, got {time_budget_s!r}")
    return b


class _GridPlanner:
    """Grid-optimal planner on a per-cell cost field (subclasses define the field)."""

    name = "grid"
    need_phi = False

    def __init__(self, config: PlannerConfig):
        self.config = config

    def cell_cost(self, p: _Prepared) -> tuple[np.ndarray | None, float]:
        """(per-cell cost c, length_weight) for ``grid_optimal``; c=None means length only."""
        raise NotImplementedError

    def plan(self, maps: MultiMap, start, goal_xy, *, time_budget_s: float | None = None,
             ranker: Ranker | None = None) -> PlannerResult:
        t0 = time.perf_counter()
        budget = _check_budget(time_budget_s)
        cost = self.config.cost
        p = _prepare(maps, start, goal_xy, cost, self.need_phi)
        grid = maps.grid
        if not grid.contains(p.start):
            return _fail(self.name, PlanStatus.START_OUTSIDE_MAP, p, None, None, t0,
                         f"start {p.start.tolist()} is outside the map {grid.extent_m}")
        if not grid.contains(p.goal):
            return _fail(self.name, PlanStatus.GOAL_OUTSIDE_MAP, p, None, None, t0,
                         f"goal_xy {p.goal.tolist()} is outside the map {grid.extent_m}")
        if budget == 0:
            return _fail(self.name, PlanStatus.NO_CANDIDATES_IN_BUDGET, p, None, None, t0, "time_budget_s=0")
        c, lw = self.cell_cost(p)
        r = grid_optimal(c, p.start, p.goal, grid=grid, free_mask=~p.blocked, length_weight=lw,
                         cost_weight=1.0, snap=True)
        t_search = (time.perf_counter() - t0) * 1e3
        if not r.ok:
            return _fail(self.name, r.status, p, None, None, t0, f"grid search: {r.status.value}")
        pts = r.points_m.copy()
        s_cell, g_cell = grid.world_to_cell(p.start), grid.world_to_cell(p.goal)
        start_used = pts[0].copy() if not np.array_equal(r.start_cell, s_cell) else p.start
        goal_used = pts[-1].copy() if not np.array_equal(r.goal_cell, g_cell) else p.goal
        if np.array_equal(r.start_cell, s_cell):
            pts[0] = p.start
        else:
            pts = np.vstack([p.start[None], pts])  # escape from the obstacle the robot stands in
        if np.array_equal(r.goal_cell, g_cell):
            pts[-1] = p.goal
        body = pts[1:] if not np.array_equal(r.start_cell, s_cell) else pts
        pc = polyline_cost(body, grid, p.rate, p.phi)
        cand = Candidate(pts, pc.cost, pc.phi_cost, float(np.sum(np.hypot(*np.diff(pts, axis=0).T))),
                         pc.collision_free)
        return PlannerResult(self.name, r.status, pts, (cand,), np.array([-r.cost]), 0, start_used, goal_used,
                             {"search": t_search, "total": (time.perf_counter() - t0) * 1e3})


class ShortestPlanner(_GridPlanner):
    """``shortest``: path length only."""

    name = "shortest"

    def cell_cost(self, p):
        return None, 1.0


class CoverOnlyPlanner(_GridPlanner):
    """``cover-only`` (EnCoMP w/o ATAVE): cover and height, no threat model."""

    name = "cover-only"

    def cell_cost(self, p):
        m = p.maps
        if "shelter" in m:
            s = np.asarray(m["shelter"], dtype=np.float64)
        elif "cover" in m:
            s = np.asarray(m["cover"], dtype=np.float64)
        else:
            raise InputError(f"cover-only needs a 'shelter' or 'cover' layer (has: {sorted(m.layers)})")
        s = np.clip(np.nan_to_num(s, nan=0.0), 0.0, 1.0)
        c = COVER_ONLY_COVER_WEIGHT * (1.0 - s)
        if "height" in m:
            h = np.asarray(m["height"], dtype=np.float64)
            if np.isfinite(h).any():
                lo, hi = np.nanmin(h), np.nanmax(h)
                hn = np.nan_to_num((h - lo) / (hi - lo), nan=0.0) if hi > lo else np.zeros_like(h)
                c = c + COVER_ONLY_HEIGHT_WEIGHT * hn
        return c, self.config.cost.length_weight if self.config.cost.length_weight > 0 else 1.0


class PhiGridPlanner(_GridPlanner):
    """``phi-grid``: grid-optimal on φ with the shared objective."""

    name = "phi-grid"
    need_phi = True

    def cell_cost(self, p):
        cost = self.config.cost
        return cost.phi_weight * p.phi, cost.length_weight


class EncompPlanner:
    """``encomp``: OMPL-roadmap candidates, ranked by a critic or by the objective.

    The planner keeps its :class:`~planners.candidates.CandidateGenerator` (and
    so the roadmap) between calls: build one per robot and replan with it.
    """

    name = "encomp"

    def __init__(self, config: PlannerConfig):
        self.config = config
        self.generator = CandidateGenerator(config.candidates, np.random.default_rng(config.seed))

    def plan(self, maps: MultiMap, start, goal_xy, *, time_budget_s: float | None = None,
             ranker: Ranker | None = None) -> PlannerResult:
        t0 = time.perf_counter()
        budget = _check_budget(time_budget_s)
        p = _prepare(maps, start, goal_xy, self.config.cost, need_phi=True)
        t_prep = (time.perf_counter() - t0) * 1e3
        cs = self.generator.generate(maps.grid, maps["phi"], p.blocked, p.start, p.goal, time_budget_s=budget)
        timings = {"prepare": t_prep, **{f"candidates_{k}": v for k, v in cs.timings_ms.items()}}
        if not cs.status.has_path:
            timings["total"] = (time.perf_counter() - t0) * 1e3
            return PlannerResult(self.name, cs.status, np.zeros((0, 2)), (), np.zeros(0), -1, cs.start_used,
                                 cs.goal_used, timings, cs.message)
        cands = cs.candidates
        tr = time.perf_counter()
        if ranker is not None:
            scores = rank_scores(ranker, maps, _as_pose(start), p.goal, cands)
        else:
            scores = -np.array([c.cost for c in cands])
        timings["rank"] = (time.perf_counter() - tr) * 1e3
        chosen = int(np.argmax(scores))
        timings["total"] = (time.perf_counter() - t0) * 1e3
        return PlannerResult(self.name, cs.status, cands[chosen].points_m, cands, scores, chosen, cs.start_used,
                             cs.goal_used, timings)


register("shortest", ShortestPlanner)
register("cover-only", CoverOnlyPlanner)
register("phi-grid", PhiGridPlanner)
register("encomp", EncompPlanner)
