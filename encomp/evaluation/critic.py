"""Ranking value of the critic: critic-ranked vs φ-cost-ranked candidates (evaluation layer).

Open-loop rollouts of the chosen candidate (closed loop costs
~40 ms per 10 Hz cycle for minutes of simulated time per run, which the shared 2-core
machine does not afford for 30+ episodes × 3 selectors):

1. Episode ``(scenario, seed)``: the start is jittered (seeded; ≤ ``jitter_m`` from the
   scenario's start, collision-free, heading within ±30° of the goal bearing) so the
   episodes differ; the simulator runs with that seed.
2. The :class:`~encomp.navigator.Navigator` (planner ``encomp``) stands still for
   ``warm_s`` (LiDAR every cycle, fused at its 5 Hz, ATAVE + candidates every replan);
   its last replan's candidate set, and the maps/pose/goal it planned on, are recorded
   by a ranker that ranks by φ cost (so the Navigator is unaffected).
3. Selectors choose among *the same* candidates, with the same inputs the Navigator's
   ranker gets:

   * ``phi``: the cheapest by the planner's objective ``∫ length + φ`` (what ``encomp``
     does without a critic);
   * ``critic``: the highest ``Q_min`` of the action the path implies (the paper's pure
     critic ranking; :class:`~encomp.navigation.GatedCritic` with ``tolerance=inf``);
   * ``gated``: :class:`~encomp.navigation.GatedCritic` (the critic among candidates
     within 10 % of the cheapest; what ``Navigator``/``plan()`` do by default).
4. Each chosen path is driven open loop (no replanning) in a fresh simulator with the
   same seed (so the threats move identically), pure pursuit (:func:`encomp.control.path.pure_pursuit`) on the true pose at
   ``speed_mps``, until the goal, a collision, the end of the path or the time limit.
   Ground truth from the simulator: exposure (fraction of 10 Hz steps in some threat's
   sight), detection, collision, goal. ``success`` = goal reached, no collision, never
   detected (the paper's).

Run: ``encomp critic-eval --episodes 10 --out FILE.jsonl [--cache DIR]`` (appends;
finished episodes are skipped, so it resumes; ``--cache`` keeps the candidate sets and drive
outcomes, so a second critic is scored on the same decisions); the summary (means with 95 % intervals, paired
differences against ``phi``) is printed and written next to it as ``FILE.summary.json``.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from encomp._io import atomic_path
from encomp.evaluation.stats import mean_interval, wilson_interval
from encomp.geometry import Pose2, wrap_angle

SELECTORS = ("phi", "critic", "gated")


class RecordingRanker:
    """Ranks by φ cost (``-cost``, the planner's own order) and keeps what it was given."""

    def __init__(self):
        self.state = None
        self.candidates = ()

    def rank(self, state, candidates):
        self.state, self.candidates = state, tuple(candidates)
        return -np.array([c.cost for c in candidates], dtype=np.float64)


def jittered_start(scenario, world, rng: np.random.Generator, jitter_m: float = 4.0) -> Pose2:
    s = scenario.start
    g = np.asarray(scenario.goal_xy, dtype=np.float64)
    for _ in range(100):
        r, a = jitter_m * math.sqrt(rng.random()), rng.uniform(-math.pi, math.pi)
        xy = s.xy + r * np.array([math.cos(a), math.sin(a)])
        if scenario.in_bounds(xy, 2.0) and world.clearance(xy[None])[0] > 1.0:
            yaw = math.atan2(g[1] - xy[1], g[0] - xy[0]) + rng.uniform(-math.pi / 6, math.pi / 6)
            return Pose2(float(xy[0]), float(xy[1]), float(wrap_angle(yaw)))
    return s


def decision(scenario, seed: int, world, warm_s: float = 1.0):
    """The Navigator's candidate set after ``warm_s`` standing still; ``(RecordingRanker, Navigator)``."""
    from encomp.types import MissionContext, Observation
    from encomp.navigator import Navigator
    from encomp.sim import Simulator

    sim = Simulator(scenario, seed=seed, world=world)
    rec = RecordingRanker()
    nav = Navigator(planner="encomp", critic=rec)
    nav.reset(MissionContext.from_scenario(scenario, sim.config.dt_s, seed))
    step = sim.last
    n = int(round(warm_s / sim.config.dt_s)) + 1
    for k in range(n):
        nav.act(Observation(step.t_s, step.odom, step.gps, sim.scan(), step.detections_xy))
        if k < n - 1:
            step = sim.step(0.0, 0.0)
    return rec, nav


def drive(scenario, seed: int, world, path: np.ndarray, speed_mps: float = 1.0, max_s: float | None = None) -> dict:
    """Pure pursuit along ``path`` on the true pose; ground-truth outcome."""
    from encomp.control.path import ReferencePath, pure_pursuit
    from encomp.sim import Simulator

    sim = Simulator(scenario, seed=seed, world=world)
    ref = ReferencePath(path)
    step = sim.last
    limit = scenario.time_limit_s if max_s is None else min(max_s, scenario.time_limit_s)
    end = np.asarray(path[-1], dtype=np.float64)
    n = n_exp = 0
    while not (step.goal_reached or step.collided or step.t_s >= limit):
        if np.hypot(*(step.pose.xy - end)) < 0.3:
            break  # end of the path short of the goal (a snapped goal): stop there
        v, w, _ = pure_pursuit(ref, step.pose, speed_mps)
        step = sim.step(v, w)
        n += 1
        n_exp += bool(step.exposed)
    return dict(exposure=n_exp / max(n, 1), reached=bool(step.goal_reached), collided=bool(step.collided),
                detected=bool(step.detected), t_s=float(step.t_s),
                success=bool(step.goal_reached and not step.collided and not step.detected))


class _CachedObservation:
    """A critic whose ``observe`` returns a stored state (so :class:`GatedCritic` runs unchanged)."""

    def __init__(self, critic, state):
        self.critic, self.state = critic, state

    def observe(self, maps, pose, goal_xy):
        return self.state

    def rank(self, state, paths):
        return self.critic.rank(state, paths)


def _decide_cached(name: str, seed: int, sc, world, warm_s: float, cache: Path | None, spec) -> dict:
    """The episode's candidate set and the critic's view of it (from ``cache`` when stored there)."""
    from learned.observe import goal_vector, robot_centric_crop

    f = cache / f"{name}-{seed:03d}.npz" if cache else None
    if f is not None and f.exists():
        z = np.load(f, allow_pickle=False)
        if json.loads(str(z["obs_spec"])) != spec.to_dict():
            raise ValueError(f"{f}: stored with another observation spec; use a new --cache")
        n = int(z["n"])
        return dict(crop=z["crop"], goal_r=z["goal_r"], pose=Pose2.from_array(z["pose"]), cost=z["cost"],
                    paths=[z[f"path{k}"] for k in range(n)], plan_s=float(z["plan_s"]))
    t0 = time.perf_counter()
    rec, _ = decision(sc, seed, world, warm_s)
    if rec.state is None or not rec.candidates:
        return {}
    st = rec.state
    out = dict(crop=robot_centric_crop(st.maps, st.pose, spec), goal_r=goal_vector(st.pose, st.goal_xy),
               pose=st.pose, cost=np.array([c.cost for c in rec.candidates]),
               paths=[np.asarray(c.points_m, dtype=np.float64) for c in rec.candidates],
               plan_s=time.perf_counter() - t0)
    if f is not None:
        f.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(f) as tmp:
            np.savez(tmp, crop=out["crop"], goal_r=out["goal_r"], pose=st.pose.as_array(), cost=out["cost"],
                     n=len(out["paths"]), plan_s=out["plan_s"], obs_spec=json.dumps(spec.to_dict()),
                     **{f"path{k}": p for k, p in enumerate(out["paths"])})
    return out


def run_episode(name: str, seed: int, critic, jitter_m: float = 4.0, warm_s: float = 1.0,
                tolerance: float = 0.1, max_s: float | None = None, cache: str | Path | None = None,
                _worlds: dict = {}) -> list[dict]:
    """One episode: one candidate set, one open-loop drive per distinct choice; a row per selector.

    ``cache``: a folder keeping each episode's candidate set and critic state (``.npz``)
    and each drive's outcome (``.json``), so another critic is evaluated on the same
    decisions without rerunning the Navigator or repeating a drive."""
    from encomp.navigation import GatedCritic
    from encomp.sim import World, load_scenario
    from learned.critic import CriticState

    if name not in _worlds:
        sc0 = load_scenario(name)
        _worlds[name] = (sc0, World(sc0))
    sc0, world = _worlds[name]
    sc = replace(sc0, start=jittered_start(sc0, world, np.random.default_rng([seed, 31]), jitter_m))
    cache = Path(cache) if cache else None
    d = _decide_cached(name, seed, sc, world, warm_s, cache, critic.obs_spec)
    if not d:
        return [dict(scenario=name, seed=seed, selector=s, error="no candidates") for s in SELECTORS]
    state = CriticState(np.asarray(d["crop"], np.float32), np.asarray(d["goal_r"], np.float32), d["pose"])
    cands = [_Cand(p, c) for p, c in zip(d["paths"], d["cost"])]
    view = _CachedObservation(critic, state)
    cost = np.asarray(d["cost"], dtype=np.float64)
    from planners.registry import RankState

    rs = RankState(None, d["pose"], np.zeros(2))  # the stored critic state stands for the maps
    scores = {"phi": -cost,
              "critic": GatedCritic(view, math.inf).rank(rs, cands),
              "gated": GatedCritic(view, tolerance).rank(rs, cands)}
    rows, done = [], {}
    for sel in SELECTORS:
        k = int(np.argmax(scores[sel]))
        if k not in done:
            fd = cache / f"{name}-{seed:03d}-c{k:02d}-{max_s}.json" if cache else None
            if fd is not None and fd.exists():
                done[k] = json.loads(fd.read_text())
            else:
                done[k] = drive(sc, seed, world, d["paths"][k], max_s=max_s)
                if fd is not None:
                    from learned.checkpoint import atomic_write_text

                    atomic_write_text(fd, json.dumps(done[k]))
        rows.append(dict(scenario=name, seed=seed, selector=sel, chosen=k, n_candidates=len(cands),
                         chosen_cost_ratio=float(cost[k] / cost.min()), same_as_phi=bool(k == int(np.argmax(-cost))),
                         start=[float(v) for v in sc.start.as_array()], plan_s=round(float(d["plan_s"]), 2), **done[k]))
    return rows


class _Cand:
    def __init__(self, points_m, cost):
        self.points_m, self.cost = np.asarray(points_m, dtype=np.float64), float(cost)


# ------------------------------------------------------------------------ statistics
def _ci_mean(x) -> list[float]:
    """``[mean, lo, hi]`` (a single value: all three the mean; none: NaN)."""
    m, lo, hi, n = mean_interval(x)
    return [m, m, m] if n == 1 else [m, lo, hi]


def _rate(k: int, n: int) -> list[float]:
    """``[rate, lo, hi]`` with the Wilson 95 % interval."""
    return [k / n if n else float("nan"), *wilson_interval(k, n)]


def summarize(rows: list[dict]) -> dict:
    """Per selector (all scenarios and per scenario): exposure mean [95 % t-interval], success /
    reached / detected / collided rates [Wilson 95 %], and the paired exposure and success
    difference against ``phi`` (same episode, same candidates)."""
    rows = [r for r in rows if "error" not in r]
    out = {}
    for scope in ["all"] + sorted({r["scenario"] for r in rows}):
        rs = [r for r in rows if scope == "all" or r["scenario"] == scope]
        phi = {(r["scenario"], r["seed"]): r for r in rs if r["selector"] == "phi"}
        block = {}
        for sel in [s for s in SELECTORS if any(r["selector"] == s for r in rs)]:
            x = [r for r in rs if r["selector"] == sel]
            n = len(x)
            b = dict(n=n, exposure_mean_ci95=_ci_mean([r["exposure"] for r in x]))
            for k in ("success", "reached", "detected", "collided", "same_as_phi"):
                b[f"{k}_rate_ci95"] = _rate(sum(bool(r[k]) for r in x), n)
            pair = [(r, phi[(r["scenario"], r["seed"])]) for r in x if (r["scenario"], r["seed"]) in phi]
            if sel != "phi" and pair:
                b["exposure_minus_phi_ci95"] = _ci_mean([a["exposure"] - p["exposure"] for a, p in pair])
                b["success_minus_phi_ci95"] = _ci_mean([float(a["success"]) - float(p["success"]) for a, p in pair])
            block[sel] = b
        out[scope] = block
    return out
