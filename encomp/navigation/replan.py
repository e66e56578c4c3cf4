"""When to plan again and which path to track (pipeline layer; robot side)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from encomp import _validate as V
from encomp.control.path import ReferencePath
from encomp.errors import InputError

__all__ = ["ReplanConfig", "ReplanPolicy"]

#: keep the tracked path unless a fresh plan is cheaper by this fraction. Without it,
#: near-equal candidates from a sampled roadmap alternate between replans and the robot
#: dithers on the spot (measured on forest: 40 s turning in place)
SWITCH_MARGIN = 0.1
#: ... and drop it when the robot is farther than this from it, m
SWITCH_OFF_PATH_M = 2.0
#: no progress of STUCK_DISTANCE_M within STUCK_TIME_S: a fresh plan replaces the tracked path
#: (the controller can hold a feasible zero command in front of an obstacle the map does not block)
STUCK_TIME_S = 5.0
STUCK_DISTANCE_M = 0.5


@dataclass(frozen=True)
class ReplanConfig:
    """Attributes:
        replan_period_s: ATAVE + planning period, s (and at once when there is no path, or
            when the robot made no progress for a while).
    """

    replan_period_s: float = 1.0

    def __post_init__(self) -> None:
        V.check_fields(self, replan_period_s=V.positive)


class ReplanPolicy:
    """Decides when a replan is due and whether a fresh plan replaces the tracked path.

    Call :meth:`reset` at the mission start; each cycle :meth:`due`; after each replan
    attempt :meth:`planned`; with a fresh path, :meth:`keep_current`.
    """

    def __init__(self, config: ReplanConfig | None = None):
        self.config = config or ReplanConfig()

    def reset(self, start_xy) -> None:
        self.last_plan_t = -math.inf
        self._anchor = (-math.inf, np.asarray(start_xy, dtype=np.float64).copy())  # where progress was last made
        self.n_stuck = 0

    def stuck(self, t_s: float, xy) -> bool:
        """True once per ``STUCK_TIME_S`` without ``STUCK_DISTANCE_M`` of progress of the robot at
        ``xy`` (m); call once per cycle."""
        xy = np.asarray(xy, dtype=np.float64)
        t0, xy0 = self._anchor
        if not math.isfinite(t0) or float(np.hypot(*(xy - xy0))) >= STUCK_DISTANCE_M:
            self._anchor = (t_s, xy.copy())
            return False
        if t_s - t0 < STUCK_TIME_S:
            return False
        self._anchor = (t_s, xy.copy())
        self.n_stuck += 1
        return True

    def due(self, t_s: float, has_path: bool, stuck: bool = False) -> bool:
        """A replan is due: stuck, a period since the last attempt, or no path to track."""
        return stuck or t_s - self.last_plan_t >= self.config.replan_period_s - 1e-9 or not has_path

    def planned(self, t_s: float) -> None:
        """A replan was attempted at ``t_s`` (done, discarded or failed): the next is a period later."""
        self.last_plan_t = t_s

    @staticmethod
    def keep_current(path_xy: np.ndarray, xy, new_path_xy: np.ndarray, cost_of) -> bool:
        """Hysteresis: keep tracking ``path_xy`` unless ``new_path_xy`` is cheaper by more
        than ``SWITCH_MARGIN``. ``cost_of(paths) -> costs`` prices polylines by the planner's
        objective on the current maps; the tracked path is priced from the robot's projection
        at ``xy`` on. A path that became blocked or more exposed costs more and is dropped at once."""
        if len(path_xy) < 2:
            return False
        try:
            ref = ReferencePath(path_xy)
        except InputError:
            return False
        xy = np.asarray(xy, dtype=np.float64)
        if float(ref.distance(xy)) > SWITCH_OFF_PATH_M:
            return False
        s = ref.project(xy)
        rest = np.vstack([ref.point(s)[None], ref.xy[ref.s > s + 1e-6]])
        if len(rest) < 2 or ref.length_m - s < 2.0:
            return False
        old, new = cost_of([rest, new_path_xy])
        return math.isfinite(old) and old <= (1.0 + SWITCH_MARGIN) * new
