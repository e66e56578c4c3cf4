"""ATAVE timings (bench): speed of the full φ and its scaling.

* :func:`run` — ``atave_ms``: full φ (lazy vantage points, viewsheds, τ, ρ along a
  trajectory, φ) on a 200×200 grid (0.5 m) with 8 vantage points.
* :func:`scaling_table` — φ time for 100²…400² cells × 1…32 vantage points.

Validation against ground truth is :mod:`encomp.evaluation.atave`.
"""
from __future__ import annotations

import time

import numpy as np

from encomp.bench import median_ms
from encomp.grid import GridSpec
from encomp.maps import MultiMap


def _synthetic_world(n: int, rng: np.random.Generator, res: float = 0.5):
    from scipy.ndimage import gaussian_filter

    g = GridSpec(0.0, 0.0, res, (n, n))
    h = gaussian_filter(rng.normal(size=g.shape), n / 25) * (n / 20)
    for _ in range(n * n // 700):  # buildings / walls
        i, j = rng.integers(0, n - 10, 2)
        a, b = rng.integers(1, 12, 2)
        h[i:i + a, j:j + b] += rng.uniform(1.0, 6.0)
    cover = np.clip(gaussian_filter((h > np.median(h) + 1).astype(float), 1.0), 0, 1)
    X, Y = g.cell_centers()
    gd = np.hypot(X - X.max(), Y - Y.max())
    return g, MultiMap(g, {"height": h, "cover": cover, "goal_dist": gd / gd.max()})


def _phi_case(n: int, n_vantage: int, rng: np.random.Generator):
    from encomp.atave import AtaveConfig, KnownThreat, ThreatBelief, assess

    g, mm = _synthetic_world(n, rng)
    size = n * g.resolution_m
    known = [KnownThreat(tuple(rng.uniform(0.05, 0.95, 2) * size), 1.0, 1.0) for _ in range(n_vantage)]
    p = ThreatBelief.from_prior(g, known).p
    cfg = AtaveConfig(max_vantage_points=n_vantage, max_range_m=50.0, min_vantage_probability=0.0)
    traj = np.stack([np.linspace(2, size - 2, 100), np.linspace(2, size - 2, 100)], 1)
    return lambda: assess(mm, p, traj, cfg)


def run(reps: int, rng: np.random.Generator) -> dict[str, float]:
    fn = _phi_case(200, 8, rng)
    n_vp = float(len(fn().vantage.weight))
    return {"atave_ms": median_ms(fn, reps), "atave_vantage_points": n_vp}


def scaling_table(reps: int = 10, seed: int = 0, sizes=(100, 200, 300, 400), vps=(1, 2, 4, 8, 16, 32)) -> list[dict]:
    """Median and min ms of the full φ per (cells, vantage points); rows as dicts
    (the min is the steadier figure on a loaded machine)."""
    rows = []
    for n in sizes:
        for m in vps:
            fn = _phi_case(n, m, np.random.default_rng(seed))
            used = len(fn().vantage.weight)
            times = []
            for _ in range(reps):
                t0 = time.perf_counter()
                fn()
                times.append((time.perf_counter() - t0) * 1e3)
            rows.append({"cells": n * n, "side": n, "vantage_points": m, "used": used,
                         "median_ms": float(np.median(times)), "min_ms": float(np.min(times))})
    return rows
