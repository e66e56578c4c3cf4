"""Policies the harness can run by name.

``straight-line`` is a reference that drives at the goal on dead-reckoned
odometry (no map, no threat model); every other name is a planner from the
``planners`` registry driven by :class:`encomp.Navigator`.
"""
from __future__ import annotations

import math

import numpy as np

from encomp.errors import InputError
from encomp.types import Action, MissionContext, Observation
from encomp.geometry import wrap_angle

__all__ = ["StraightLinePolicy", "make_policy", "policy_names"]


class StraightLinePolicy:
    """Heading controller straight at the goal on odometry (a reference, not a planner)."""

    name = "straight-line"

    def __init__(self, speed_mps: float = 1.0):
        self.speed_mps = speed_mps

    @property
    def config(self) -> dict:
        """Its one setting, for the run log."""
        return {"speed_mps": self.speed_mps}

    def reset(self, context: MissionContext) -> None:
        self.goal = np.asarray(context.goal_xy, dtype=float)

    def act(self, obs: Observation) -> Action:
        p = obs.odom.pose
        err = wrap_angle(math.atan2(self.goal[1] - p.y_m, self.goal[0] - p.x_m) - p.yaw_rad)
        dist = math.hypot(self.goal[0] - p.x_m, self.goal[1] - p.y_m)
        v = self.speed_mps * max(0.0, math.cos(err)) * min(1.0, dist / 2.0 + 0.2)
        return Action(v, 2.0 * err, mode="track", est_pose=p)


#: Navigator variants evaluated under their own name: ``encomp-phi`` is ``encomp`` with its
#: candidates ranked by the φ objective instead of the CQL critic (the critic's ranking value).
ABLATIONS = {"encomp-phi": {"planner": "encomp", "use_critic": False}}


def policy_names() -> list[str]:
    from planners.registry import names as planner_names

    return ["straight-line", *planner_names(), *ABLATIONS]


def make_policy(name: str, **kwargs):
    """A fresh policy for ``name`` (raises :class:`InputError` naming unknown planners)."""
    if name == "straight-line":
        return StraightLinePolicy(**kwargs)
    known = policy_names()
    if name not in known:
        raise InputError(f"planner {name!r} does not exist (known: {', '.join(known)})")
    from encomp.navigator import Navigator

    if name in ABLATIONS:
        nav = Navigator(**{**ABLATIONS[name], **kwargs})
        nav.name = name
        return nav
    return Navigator(planner=name, **kwargs)
