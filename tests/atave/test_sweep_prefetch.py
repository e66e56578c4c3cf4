"""The sweep cache's prefetch (the previous call's vantage points swept two at a time on a
worker thread when the map changed) gives τ bit for bit equal to serial sweeps."""
import importlib

import numpy as np

from encomp.atave import AtaveConfig
from encomp.atave._sweepcache import SweepCache, sweep_cache
from encomp.grid import GridSpec

A = importlib.import_module("encomp.atave.assess")


def _maps(rng, n):
    gnd = rng.normal(0.0, 0.2, (n, n))
    h = gnd + np.where(rng.random((n, n)) < 0.15, rng.uniform(0.5, 4.0, (n, n)), 0.0)
    under = np.where(rng.random((n, n)) < 0.05, gnd + 1.5, np.nan)
    h = np.where(under == under, np.maximum(h, gnd + 3.0), h)
    unknown = rng.random((n, n)) < 0.3
    h[unknown] = gnd[unknown] = under[unknown] = np.nan
    return h, gnd, under


def test_prefetched_sweeps_equal_serial_ones_over_map_changes():
    rng = np.random.default_rng(7)
    n = 64
    grid = GridSpec(0.0, 0.0, 0.5, (n, n))
    h, gnd, under = _maps(rng, n)
    p = np.zeros((n, n))
    for i, j in rng.integers(0, n, (6, 2)):
        p[i, j] = rng.uniform(0.2, 0.9)
    p[5, 5] = 0.7
    h[5, 5] = gnd[5, 5] = np.nan  # an observer on an unknown cell: the map-median ground rule
    cfg = AtaveConfig(max_range_m=12.0, vantage_radius_m=0.5)
    cache = sweep_cache()
    saved = SweepCache.prefetch_threads
    n0 = cache.n_prefetched
    try:
        for step in range(6):
            if step % 2:  # a fused scan: cells change in every box, so every sweep is redone
                for _ in range(40):
                    i, j = rng.integers(0, n, 2)
                    h[i, j] = rng.uniform(0.0, 4.0)
                    gnd[i, j] = min(gnd[i, j], h[i, j]) if gnd[i, j] == gnd[i, j] else 0.0
            if step == 4:
                p = np.roll(p, 2, axis=1)  # partly other vantage points
            SweepCache.prefetch_threads = True
            a = A.threat_tau(h, grid, p, cfg, ground_m=gnd, underside_m=under)
            ref = A.threat_tau(h, grid, p, cfg, ground_m=gnd, underside_m=under, reuse_sweeps=False)
            np.testing.assert_array_equal(a.tau, ref.tau)
            np.testing.assert_array_equal(a.vantage.ij, ref.vantage.ij)
    finally:
        SweepCache.prefetch_threads = saved
    assert cache.n_prefetched > n0  # the prefetch ran (the test is not vacuous)
