"""Ranking value of the critic in closed loop: critic-ranked vs φ-cost-ranked candidates (top layer).

Per decision (1 s): fuse the LiDAR scan into maps (:class:`learned.rawmaps.MapBuilder`,
estimated pose = wheel odometry), make ``K`` candidate paths (a via point 8 m out
at a fan of bearings around the goal direction, then straight to the goal),
keep those whose first 8 m clear the height map (both selectors choose among
the same feasible set),
pick one by

* ``phi``: the smallest ``Σ τ·(1 − shelter)·Δs + w_len·length`` along the path
  (a φ-style cost: exposure where there is no cover, plus length), or
* ``critic``: the highest ``Q_min`` of the action the path implies,

and drive its action for one decision period. Detection does not end an
episode (exposure is measured over the whole drive); ``success`` follows the
paper (goal reached, no collision, never detected), ``reached`` ignores detection. Ground truth (exposure, collision,
detection, goal) comes from the simulator. Until the planning issue's OMPL
candidates and ``encomp.plan`` land, this is the stand-in harness.

Run: ``python -m encomp.critic_eval --episodes 10 --out FILE.json``.
"""
from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from encomp.geometry import Pose2


def candidates(pose: Pose2, goal, k: int = 9, via_m: float = 8.0) -> list[np.ndarray]:
    g = np.asarray(goal, float)
    base = math.atan2(g[1] - pose.y_m, g[0] - pose.x_m)
    out = []
    for d in np.linspace(-math.radians(80), math.radians(80), k):
        via = pose.xy + via_m * np.array([math.cos(base + d), math.sin(base + d)])
        n1 = np.linspace(0, 1, 9)[:, None]
        seg1 = pose.xy[None] + n1 * (via - pose.xy)[None]
        L = float(np.hypot(*(g - via)))
        n2 = np.linspace(0, 1, max(2, int(L / 1.0)))[1:, None]
        out.append(np.vstack([seg1, via[None] + n2 * (g - via)[None]]))
    return out


def feasible(mm, path: np.ndarray, horizon_m: float = 8.0, radius_m: float = 0.4, h_max_m: float = 0.5) -> bool:
    """No cell taller than ``h_max_m`` within ``radius_m`` of the first ``horizon_m`` of the path."""
    from learned.rewards import disc_cells

    seg = np.hypot(*np.diff(path, axis=0).T)
    s = np.r_[0.0, np.cumsum(seg)]
    keep = s <= horizon_m
    pts = path[keep]
    if len(pts) < 2:
        pts = path[:2]
    L = np.r_[0.0, np.cumsum(np.hypot(*np.diff(pts, axis=0).T))]
    q = np.arange(0.0, L[-1] + 1e-9, 0.25)
    dense = np.stack([np.interp(q, L, pts[:, 0]), np.interp(q, L, pts[:, 1])], 1)
    cells = disc_cells(mm.grid, dense, radius_m)
    h = np.nan_to_num(mm["height"][cells[:, 0], cells[:, 1]], nan=0.0)
    return not bool(np.any(h > h_max_m))


def phi_cost(mm, path: np.ndarray, w_len: float = 0.05) -> float:
    seg = np.hypot(*np.diff(path, axis=0).T)
    mid = 0.5 * (path[1:] + path[:-1])
    tau = np.nan_to_num(mm.sample("tau", mid, fill=0.0))
    sh = np.nan_to_num(mm.sample("shelter", mid, fill=0.0))
    cov = np.nan_to_num(mm.sample("cover", mid, fill=0.0))
    blocked = (cov > 0.3) * 50.0  # driving into cover is not an option
    return float(np.sum((tau * (1.0 - sh) + blocked) * seg) + w_len * seg.sum())


def run_episode(name: str, seed: int, selector: str, critic=None, max_s: float | None = None) -> dict:
    from encomp.sim import Simulator, load_scenario
    from learned.observe import action_from_path
    from learned.rawmaps import MapBuilder

    sc = load_scenario(name)
    sim = Simulator(sc, seed=seed)
    thr = [dict(waypoints=[list(w) for w in t.waypoints], eye_height_m=t.eye_height_m, range_m=t.range_m)
           for t in sc.threats]
    mb = MapBuilder(sc.bounds_m, 0.5, threats=thr, mount_height_m=sim.config.lidar.mount_height_m)
    step = sim.last
    limit = sc.time_limit_s if max_s is None else min(max_s, sc.time_limit_s)
    n_exposed = n = 0
    per = int(round(1.0 / sim.config.dt_s))
    # detection does not end the episode here, so exposure is measured over the whole drive
    def over(st):
        return st.goal_reached or st.collided or st.t_s >= limit

    while not over(step):
        pose = step.odom.pose
        scan = sim.scan()
        mb.add_scan(scan.points_sensor, pose)
        threat_xy = np.array([t.position_at(0.0)[0] for t in sc.threats])  # the prior: known posts
        mm = mb.maps(threat_xy)
        cands = candidates(pose, sc.goal_xy)
        ok = [c for c in cands if feasible(mm, c)]  # both selectors choose among the same feasible set
        cands = ok or cands
        if selector == "phi":
            best = int(np.argmin([phi_cost(mm, c) for c in cands]))
        else:
            st = critic.observe(mm, pose, sc.goal_xy)
            best = critic.rank(st, cands).best
        for _ in range(per):
            v, w = action_from_path(cands[best], step.odom.pose, speed_mps=1.0)
            step = sim.step(v, w)
            n += 1
            n_exposed += step.exposed
            if over(step):
                break
    success = bool(step.goal_reached and not step.collided and not step.detected)
    return dict(scenario=name, seed=seed, selector=selector, success=success, exposure=n_exposed / max(n, 1),
                collided=bool(step.collided), detected=bool(step.detected), reached=bool(step.goal_reached),
                t_s=float(step.t_s))


def _ci_mean(x):
    x = np.asarray(x, float)
    if len(x) < 2:
        return [float(x.mean()) if len(x) else float("nan")] * 3
    h = 1.96 * x.std(ddof=1) / math.sqrt(len(x))
    return [float(x.mean()), float(x.mean() - h), float(x.mean() + h)]


def _wilson(k, n):
    if n == 0:
        return [float("nan")] * 3
    p = k / n
    z = 1.96
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return [p, c - h, c + h]


def summarize(rows: list[dict]) -> dict:
    summary = {}
    for sel in sorted({r["selector"] for r in rows}):
        rs = [r for r in rows if r["selector"] == sel]
        summary[sel] = dict(n=len(rs), exposure_mean_ci95=_ci_mean([r["exposure"] for r in rs]),
                            success_rate_ci95=_wilson(sum(r["success"] for r in rs), len(rs)),
                            reached_rate_ci95=_wilson(sum(r["reached"] for r in rs), len(rs)))
    return summary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m encomp.critic_eval")
    ap.add_argument("--episodes", type=int, default=10, help="seeds per scenario")
    ap.add_argument("--scenarios", default="urban,forest,mixed")
    ap.add_argument("--selectors", default="phi,critic")
    ap.add_argument("--critic", default=None, help="critic.json (default: the shipped one)")
    ap.add_argument("--out", required=True, help="JSONL of episodes (appended; finished episodes are skipped)")
    ap.add_argument("--max-s", type=float, default=None)
    a = ap.parse_args(argv)
    from pathlib import Path

    from learned.critic import Critic, load_default_critic

    import torch

    torch.set_num_threads(1)  # batch-1 inference: one thread is fastest and leaves a core to the sim
    sels = a.selectors.split(",")
    critic = None
    if "critic" in sels:
        critic = Critic.from_checkpoint(a.critic) if a.critic else load_default_critic()
    out = Path(a.out)
    rows = [json.loads(l) for l in out.read_text().splitlines() if l.strip()] if out.exists() else []
    done = {(r["scenario"], r["seed"], r["selector"]) for r in rows}
    for seed in range(a.episodes):
        for name in a.scenarios.split(","):
            for sel in sels:
                if (name, seed, sel) in done:
                    continue
                t0 = time.time()
                r = run_episode(name, seed, sel, critic, a.max_s)
                r["wall_s"] = round(time.time() - t0, 1)
                rows.append(r)
                with open(out, "a") as f:
                    f.write(json.dumps(r) + "\n")
                print(json.dumps(r), flush=True)
    print(json.dumps(summarize(rows), indent=1))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
