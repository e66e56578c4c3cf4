"""One closed-loop run: a policy drives the simulated robot; the truth is recorded.

A *policy* is anything with ``reset(context)`` and ``act(obs) -> Action``; the
:class:`encomp.Navigator` is one. The policy sees only what a robot sees (odometry,
GPS, LiDAR, its own threat detections, the mission and the known-threat priors);
the runner records what really happened (true pose, true sight lines, true cover).
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from encomp.evaluation.metrics import EvalConfig, RunMetrics, compute_metrics
from encomp.sim import COVER_KINDS, Scenario, Simulator
from encomp.types import MODES, Action, MissionContext, Observation, Policy
from encomp.sim.footprints import objects_clearance

__all__ = ["RunRecord", "run_episode", "policy_config"]




def policy_config(policy) -> dict:
    """What a run log records about ``policy``: ``class`` (its type name), ``name``,
    ``config`` (its ``config`` attribute: a dataclass as :func:`dataclasses.asdict`, or a
    dict; absent when it has none), ``schedule`` (a wrapper's dataclass ``schedule``, e.g.
    a fault injector's) and ``inner`` (the wrapped policy's entry, for wrappers with an
    ``inner`` policy). Values are what ``asdict`` gives (tuples, numbers, strings, None)."""
    out: dict[str, Any] = {"class": type(policy).__name__, "name": getattr(policy, "name", type(policy).__name__)}
    cfg = getattr(policy, "config", None)
    if dataclasses.is_dataclass(cfg) and not isinstance(cfg, type):
        out["config"] = dataclasses.asdict(cfg)
    elif isinstance(cfg, dict):
        out["config"] = dict(cfg)
    sched = getattr(policy, "schedule", None)
    if dataclasses.is_dataclass(sched) and not isinstance(sched, type):
        out["schedule"] = dataclasses.asdict(sched)
    inner = getattr(policy, "inner", None)
    if inner is not None and inner is not policy:
        out["inner"] = policy_config(inner)
    return out


@dataclass
class RunRecord:
    """The true per-step record of a run plus the policy's log.

    ``scenario`` is the scenario's name; ``scenario_spec`` the scenario itself and
    ``policy_config`` the policy's settings (:func:`policy_config`), both written into
    the run log so that it replays on its own."""

    scenario: str
    policy: str
    seed: int
    scenario_spec: Scenario | None = None
    policy_config: dict | None = None
    t_s: list = field(default_factory=list)
    pose: list = field(default_factory=list)
    est_pose: list = field(default_factory=list)
    cmd: list = field(default_factory=list)
    exposed: list = field(default_factory=list)
    in_sight: list = field(default_factory=list)
    threat_xy: list = field(default_factory=list)
    cover_clearance: list = field(default_factory=list)
    mode: list = field(default_factory=list)
    cycle_ms: list = field(default_factory=list)
    stage_ms: dict = field(default_factory=dict)
    plans: list = field(default_factory=list)
    metrics: RunMetrics | None = None
    error: str | None = None
    wall_s: float = 0.0

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "t_s": np.asarray(self.t_s, float), "pose": np.asarray(self.pose, float).reshape(-1, 3),
            "est_pose": np.asarray(self.est_pose, float).reshape(-1, 3), "cmd": np.asarray(self.cmd, float).reshape(-1, 2),
            "exposed": np.asarray(self.exposed, bool), "in_sight": np.asarray(self.in_sight, bool),
            "threat_xy": np.asarray(self.threat_xy, float), "cover_clearance": np.asarray(self.cover_clearance, float),
            "mode": np.asarray([MODES.index(m) if m in MODES else -1 for m in self.mode], np.int8),
            "cycle_ms": np.asarray(self.cycle_ms, float),
        }


def run_episode(scenario: Scenario, policy: Policy, seed: int, eval_config: EvalConfig = EvalConfig(),
                sim: Simulator | None = None, scan_every: int = 1, keep_plans_every_s: float = 1.0,
                max_time_s: float | None = None) -> RunRecord:
    """Run ``policy`` on ``scenario`` until the goal, a collision or the time limit.

    Detection does not end the run (the whole mission's exposure is measured); it
    makes the run a failure. An exception in the policy ends the run, recorded in
    ``RunRecord.error`` (the evaluation harness goes on with the next run).
    """
    sim = sim or Simulator(scenario, seed=seed)
    cover_objs = tuple(o for o in scenario.objects if o.kind in COVER_KINDS)
    rec = RunRecord(scenario.name, getattr(policy, "name", type(policy).__name__), seed, scenario_spec=scenario,
                    policy_config=policy_config(policy))
    t0 = time.perf_counter()
    step = sim.last
    last_plan_t = -math.inf
    limit = scenario.time_limit_s if max_time_s is None else min(max_time_s, scenario.time_limit_s)

    def record(st, action: Action | None, cycle_ms: float):
        rec.t_s.append(st.t_s)
        rec.pose.append(st.pose.as_array())
        rec.est_pose.append(action.est_pose.as_array() if action and action.est_pose else np.full(3, np.nan))
        rec.cmd.append([action.v_mps, action.omega_radps] if action else [0.0, 0.0])
        rec.exposed.append(st.exposed)
        rec.in_sight.append(st.threats.in_sight.copy())
        rec.threat_xy.append(st.threats.xy_m.copy())
        d = objects_clearance(cover_objs, st.pose.xy[None])[0][0] if cover_objs else np.inf
        rec.cover_clearance.append(d)
        rec.mode.append(action.mode if action else "stop")
        rec.cycle_ms.append(cycle_ms)

    try:
        policy.reset(MissionContext.from_scenario(scenario, sim.config.dt_s, seed))
        k = 0
        while True:
            scan = sim.scan() if k % max(scan_every, 1) == 0 else None
            obs = Observation(step.t_s, step.odom, step.gps, scan, step.detections_xy)
            c0 = time.perf_counter()
            action = policy.act(obs)
            cyc = (time.perf_counter() - c0) * 1e3
            for name, ms in action.timings_ms.items():
                rec.stage_ms.setdefault(name, []).append(ms)
            if action.plan is not None and action.plan.t_s - last_plan_t >= keep_plans_every_s - 1e-9:
                rec.plans.append(action.plan)
                last_plan_t = action.plan.t_s
            record(step, action, cyc)
            if step.goal_reached or step.collided or step.t_s >= limit:
                break
            step = sim.step(float(action.v_mps), float(action.omega_radps))
            k += 1
    except Exception as exc:  # recorded, never raised: the evaluation goes on
        rec.error = f"{type(exc).__name__}: {exc}"
    rec.wall_s = time.perf_counter() - t0
    a = rec.arrays()
    if len(a["t_s"]) == 0:
        a = {"t_s": np.zeros(1), "pose": np.asarray([scenario.start.as_array()]), "exposed": np.zeros(1, bool),
             "cover_clearance": np.full(1, np.inf)}
    rec.metrics = compute_metrics(
        a["t_s"], a["pose"][:, :2], a["exposed"], a["cover_clearance"],
        reached_goal=bool(step.goal_reached) and rec.error is None, collided=bool(sim.collided),
        detected=bool(step.detected), timed_out=bool(step.t_s >= limit and not step.goal_reached),
        config=eval_config, est_xy_m=a["est_pose"][:, :2] if "est_pose" in a else None,
    )
    return rec
