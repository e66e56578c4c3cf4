"""``cycle_ms``: one full Navigator cycle (localize, perceive + fuse, ATAVE, K=16
candidates, critic ranking, MPC) on ``urban`` with 8 known threats."""
from __future__ import annotations

from dataclasses import replace

import numpy as np


def run(reps: int, rng: np.random.Generator) -> dict[str, float]:
    from encomp.types import MissionContext, Observation
    from encomp.navigator import Navigator
    from encomp.sim import Simulator, ThreatSpec, load_scenario

    scn = load_scenario("urban")
    extra = [(20.0, 80.0), (60.0, 95.0), (100.0, 80.0), (10.0, 100.0), (110.0, 110.0)]
    threats = scn.threats + tuple(ThreatSpec(waypoints=(xy,)) for xy in extra)
    scn = replace(scn, threats=threats)
    sim = Simulator(scn, seed=0)
    nav = Navigator(planner="encomp", replan_period_s=1e-3)  # replan every cycle: the full pipeline each time
    nav.reset(MissionContext.from_scenario(scn, sim.config.dt_s, 0))
    stages: dict[str, list[float]] = {}
    cycles = []
    step = sim.last
    for k in range(reps + 3):
        obs = Observation(step.t_s, step.odom, step.gps, sim.scan(), step.detections_xy)
        a = nav.act(obs)
        if k >= 3:
            cycles.append(a.timings_ms.get("cycle_ms", np.nan))
            for name, ms in a.timings_ms.items():
                if not name.startswith("planner.") and name != "cycle_ms":
                    stages.setdefault(name, []).append(ms)
        step = sim.step(a.v_mps, a.omega_radps)
    out = {"cycle_ms": float(np.median(cycles)), "cycle_threats": float(len(threats))}
    out.update({f"cycle.{k}": float(np.median(v)) for k, v in stages.items()})
    return out
