"""Planner figures: K=16 OMPL-roadmap candidates on 200×200 synthetic φ fields.

Keys:
    candidates_ms       median wall time of one warm ``generate`` (roadmap reused,
                        new φ and obstacle field each call), K=16, 200×200 cells of 0.5 m
    candidates_cold_ms  median of a cold call (OMPL PRM roadmap grown in the call)
    grid_optimal_ms     median of the grid reference (A*) on the same fields
    candidates_best_ratio      median over fields of best-candidate J / grid-optimal J
                               (both evaluated with the same polyline integral)
    candidates_valid           median number of valid candidates (of 16)
    candidates_hausdorff_m     median pairwise Hausdorff distance between candidates, m
    candidates_cpu_ms, candidates_cold_cpu_ms  the same calls in process CPU time (a
                        steadier figure than wall time on a shared, loaded machine)
"""
from __future__ import annotations

import itertools

import numpy as np

from encomp.bench import median_ms

N_FIELDS = 4


def _cpu_median_ms(fn, reps: int, warmup: int = 2) -> float:
    import time

    for _ in range(warmup):
        fn()
    t = []
    for _ in range(reps):
        c0 = time.process_time()
        fn()
        t.append((time.process_time() - c0) * 1e3)
    return float(np.median(t))


def quality(gen, fields, cc):
    """Per-field (ratio, n_valid, median pairwise Hausdorff) of a cold call."""
    from planners import grid_optimal
    from planners.costs import polyline_cost, rate_field
    from planners.roadmap import polyline_hausdorff

    out = []
    for f, blocked in fields:
        gen.reset()
        cs = gen.generate(f.grid, f.phi, blocked, f.start_xy, f.goal_xy)
        rate = rate_field(f.phi, blocked, cc)
        ref = grid_optimal(cc.phi_weight * f.phi, f.start_xy, f.goal_xy, grid=f.grid, free_mask=~blocked,
                           length_weight=cc.length_weight)
        ref_j = polyline_cost(ref.points_m, f.grid, rate, f.phi).cost
        best = cs.candidates[0].cost if cs.candidates else np.inf
        hs = [polyline_hausdorff(a.points_m, b.points_m) for a, b in itertools.combinations(cs.candidates, 2)]
        out.append((best / ref_j, sum(c.valid for c in cs.candidates), float(np.median(hs)) if hs else 0.0))
    return out


def run(reps: int, rng: np.random.Generator) -> dict[str, float]:
    from planners.candidates import CandidateConfig, CandidateGenerator
    from planners.costs import inflate_blocked
    from planners import grid_optimal
    from planners.synthetic import synthetic_field

    cfg = CandidateConfig(k=16)
    cc = cfg.cost
    fields = []
    for _ in range(N_FIELDS):
        f = synthetic_field(rng)
        fields.append((f, inflate_blocked(f.obstacle, f.grid.resolution_m, cc.robot_radius_m)))
    gen = CandidateGenerator(cfg, np.random.default_rng(int(rng.integers(1 << 31))))
    k = [0]

    def warm():
        f, b = fields[k[0] % N_FIELDS]
        k[0] += 1
        gen.generate(f.grid, f.phi, b, f.start_xy, f.goal_xy)

    def cold():
        gen.reset()
        warm()

    def grid_ref():
        f, b = fields[k[0] % N_FIELDS]
        k[0] += 1
        grid_optimal(cc.phi_weight * f.phi, f.start_xy, f.goal_xy, grid=f.grid, free_mask=~b,
                     length_weight=cc.length_weight)

    cold_ms = median_ms(cold, reps)
    warm_ms = median_ms(warm, reps)
    grid_ms = median_ms(grid_ref, reps)
    cold_cpu = _cpu_median_ms(cold, reps)
    warm_cpu = _cpu_median_ms(warm, reps)
    q = quality(gen, fields, cc)
    return {
        "candidates_ms": warm_ms,
        "candidates_cold_ms": cold_ms,
        "grid_optimal_ms": grid_ms,
        "candidates_cpu_ms": warm_cpu,
        "candidates_cold_cpu_ms": cold_cpu,
        "candidates_best_ratio": float(np.median([r for r, _, _ in q])),
        "candidates_valid": float(np.median([v for _, v, _ in q])),
        "candidates_hausdorff_m": float(np.median([h for _, _, h in q])),
    }
