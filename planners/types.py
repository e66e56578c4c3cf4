"""Typed statuses and results shared by every planner (layer 3).

Planners never return bare tuples or ``None``: a :class:`PlannerResult` (or a
:class:`GridPath` from :func:`planners.grid_optimal`) always comes back, with
a :class:`PlanStatus` saying whether a path exists. Conditions the closed
loop must survive (goal unreachable, start blocked, no candidate within the
time budget) are statuses, not exceptions; malformed input (wrong shapes,
negative costs, bad config values) raises :class:`encomp.errors.InputError`
or :class:`encomp.errors.ConfigError` naming the argument and the value.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

__all__ = ["PlanStatus", "GridPath", "Candidate", "PlannerResult"]


class PlanStatus(str, Enum):
    """Outcome of a planning query.

    ``OK`` and ``OK_SNAPPED`` carry a path; every other value carries none.
    ``OK_SNAPPED`` means the start and/or goal lay in a blocked cell and was
    moved to the nearest free cell (see ``PlannerResult.start_used`` /
    ``goal_used``).
    """

    OK = "ok"
    OK_SNAPPED = "ok_snapped"
    START_BLOCKED = "start_blocked"            # no free cell near the start
    GOAL_BLOCKED = "goal_blocked"              # no free cell near the goal
    START_OUTSIDE_MAP = "start_outside_map"
    GOAL_OUTSIDE_MAP = "goal_outside_map"
    GOAL_UNREACHABLE = "goal_unreachable"      # start and goal in different free components
    NO_CANDIDATES_IN_BUDGET = "no_candidates_in_budget"

    @property
    def has_path(self) -> bool:
        return self in (PlanStatus.OK, PlanStatus.OK_SNAPPED)


@dataclass(frozen=True)
class GridPath:
    """Result of :func:`planners.grid_optimal`.

    Attributes:
        status: see :class:`PlanStatus`.
        cells: ``(N, 2)`` int64 ``(i, j)`` cells from start to goal (``(0, 2)`` when no path).
        points_m: ``(N, 2)`` world cell centres in m when a grid was given, else the
            cell indices as floats.
        cost: total edge cost (see :func:`planners.grid_optimal` for the rule); ``inf`` when no path.
        length: path length, m with a grid, cells without; ``inf`` when no path.
        expanded: number of cells the search settled (for diagnostics).
        start_cell, goal_cell: the cells actually used (after snapping), ``(2,)`` int64.
    """

    status: PlanStatus
    cells: np.ndarray
    points_m: np.ndarray
    cost: float
    length: float
    expanded: int
    start_cell: np.ndarray
    goal_cell: np.ndarray

    @property
    def ok(self) -> bool:
        return self.status.has_path


@dataclass(frozen=True)
class Candidate:
    """One candidate path.

    Attributes:
        points_m: ``(N, 2)`` world polyline from the robot to the goal, m.
        cost: the objective ``∫ (length_weight + phi_weight·φ) ds`` along the polyline.
        phi_cost: ``∫ φ ds`` alone (m·φ units).
        length_m: polyline length, m.
        valid: collision-free at the robot radius (exact check of every cell the
            polyline crosses on the obstacle mask inflated by the radius).
    """

    points_m: np.ndarray
    cost: float
    phi_cost: float
    length_m: float
    valid: bool

    @property
    def xy(self) -> np.ndarray:
        """Alias of ``points_m`` (what the critic reads from a candidate)."""
        return self.points_m


@dataclass(frozen=True)
class PlannerResult:
    """What every registered planner returns.

    Attributes:
        planner: registry name of the planner that produced it.
        status: see :class:`PlanStatus`.
        path_m: ``(N, 2)`` chosen world polyline, m (``(0, 2)`` when no path).
        candidates: all candidates, in generation order (a single-path planner
            returns its path as the only candidate).
        scores: ``(len(candidates),)`` score per candidate, higher is better
            (the ranker's value, or minus the objective cost).
        chosen: index into ``candidates`` of ``path_m`` (-1 when no path).
        start_used, goal_used: ``(2,)`` world points actually planned between
            (after snapping out of obstacles), m.
        timings_ms: per-step wall times, ms.
        message: human-readable detail for non-OK statuses.
    """

    planner: str
    status: PlanStatus
    path_m: np.ndarray
    candidates: tuple[Candidate, ...]
    scores: np.ndarray
    chosen: int
    start_used: np.ndarray
    goal_used: np.ndarray
    timings_ms: dict[str, float] = field(default_factory=dict)
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status.has_path
