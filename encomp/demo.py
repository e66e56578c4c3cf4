"""The demo run (top layer): simulate a scenario and drive the robot to the goal.

Until the full pipeline lands, the robot drives the straight line to the goal with
a heading controller (this is the ``shortest``-style reference, not covert
navigation). The summary is measured on the simulator's ground truth.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from encomp.geometry import path_length, wrap_angle
from encomp.sim import Simulator, load_scenario

__all__ = ["DemoResult", "run_straight_line", "write_json_atomic"]


@dataclass(frozen=True)
class DemoResult:
    scenario: str
    controller: str
    seed: int
    reached_goal: bool
    collided: bool
    detected: bool
    timed_out: bool
    time_s: float
    length_m: float
    exposure_pct: float
    n_collisions: int
    steps: int


def write_json_atomic(path: Path, obj) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj, indent=2))
    os.replace(tmp, path)


def run_straight_line(scenario: str, seed: int | None = None, speed_mps: float = 1.0,
                      stop_on_detection: bool = False) -> tuple[DemoResult, np.ndarray, np.ndarray]:
    """Drive straight at the goal. Returns the result, the true ``(N, 2)`` xy and the
    per-step exposure mask."""
    scn = load_scenario(scenario)
    sim = Simulator(scn, seed=seed)
    goal = np.asarray(scn.goal_xy)
    xy, exposed = [sim.pose.xy], [sim.last.exposed]
    n_coll = 0
    step = sim.last
    while not (step.goal_reached or step.timed_out or (stop_on_detection and step.detected)):
        p = sim.pose
        bearing = math.atan2(goal[1] - p.y_m, goal[0] - p.x_m)
        err = wrap_angle(bearing - p.yaw_rad)
        dist = math.hypot(goal[0] - p.x_m, goal[1] - p.y_m)
        v = speed_mps * max(0.0, math.cos(err)) * min(1.0, dist / 2.0 + 0.2)
        step = sim.step(v, 2.0 * err)
        n_coll += int(step.collided)
        xy.append(sim.pose.xy)
        exposed.append(step.exposed)
        if step.collided:
            break
    xy_a, ex_a = np.asarray(xy), np.asarray(exposed)
    res = DemoResult(
        scenario=scn.name, controller="straight-line", seed=sim.seed, reached_goal=step.goal_reached,
        collided=n_coll > 0, detected=step.detected, timed_out=step.timed_out and not step.goal_reached,
        time_s=sim.t_s, length_m=path_length(xy_a), exposure_pct=100.0 * float(ex_a.mean()),
        n_collisions=n_coll, steps=sim.n_steps,
    )
    return res, xy_a, ex_a


def run_demo(scenario: str, out_dir: Path, seed: int | None = None) -> Path:
    from encomp.plots.scenario import save_scenario_figure

    out_dir.mkdir(parents=True, exist_ok=True)
    res, xy, ex = run_straight_line(scenario, seed)
    sim = Simulator(load_scenario(scenario), seed=seed)
    save_scenario_figure(sim, out_dir / "top_view.png", trajectories=[("robot (straight line)", xy, "black", ex)],
                         title=f"{res.scenario}: exposure {res.exposure_pct:.1f} %, collisions {res.n_collisions}")
    write_json_atomic(out_dir / "summary.json", asdict(res))
    return out_dir
