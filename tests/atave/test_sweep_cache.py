"""The sweep reuse between ATAVE calls (encomp.atave._sweepcache) is exact: over any
sequence of map edits, τ with reuse equals τ computed afresh, bit for bit."""
import importlib

import numpy as np
from hypothesis import given, settings, strategies as st

from encomp.atave import AtaveConfig
from encomp.atave._sweepcache import SweepCache, sweep_cache
from encomp.atave.viewshed import _sweep_one
from encomp.grid import GridSpec

A = importlib.import_module("encomp.atave.assess")


def _maps(rng, n=48, nan_share=0.3, overhang_share=0.05):
    gnd = rng.normal(0.0, 0.2, (n, n))
    h = gnd + np.where(rng.random((n, n)) < 0.15, rng.uniform(0.5, 4.0, (n, n)), 0.0)
    under = np.where(rng.random((n, n)) < overhang_share, gnd + 1.5, np.nan)
    h = np.where(under == under, np.maximum(h, gnd + 3.0), h)
    unknown = rng.random((n, n)) < nan_share
    h[unknown] = np.nan
    gnd[unknown] = np.nan
    under[unknown] = np.nan
    return h, gnd, under


def _edit(rng, h, gnd, under, n_cells):
    """A few cells near one spot change (a fused scan)."""
    h, gnd, under = h.copy(), gnd.copy(), under.copy()
    n = h.shape[0]
    c = rng.integers(0, n, 2)
    for _ in range(n_cells):
        i, j = np.clip(c + rng.integers(-4, 5, 2), 0, n - 1)
        r = rng.random()
        if r < 0.4:
            h[i, j] = rng.uniform(0, 4)
        elif r < 0.7:
            gnd[i, j] = rng.normal(0, 0.3)
        elif r < 0.85:
            h[i, j] = gnd[i, j] = under[i, j] = np.nan
        else:
            under[i, j] = 1.0
    return h, gnd, under


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), overhangs=st.booleans())
def test_reuse_equals_fresh_over_edits(seed, overhangs):
    rng = np.random.default_rng(seed)
    n = 48
    grid = GridSpec(0.0, 0.0, 0.5, (n, n))
    h, gnd, under = _maps(rng, n)
    p = np.zeros((n, n))
    for _ in range(5):
        i, j = rng.integers(0, n, 2)
        p[i, j] = rng.uniform(0.1, 0.9)
    cfg = AtaveConfig(max_range_m=float(rng.uniform(3.0, 15.0)), vantage_radius_m=0.5)
    for step in range(6):
        if step % 2:
            h, gnd, under = _edit(rng, h, gnd, under, int(rng.integers(1, 12)))
        if step == 4:
            p = np.roll(p, 3, axis=0)  # other vantage points
        kw = dict(ground_m=gnd, underside_m=under if overhangs else None)
        a = A.threat_tau(h, grid, p, cfg, **kw)
        b = A.threat_tau(h, grid, p, cfg, **kw, reuse_sweeps=False)
        np.testing.assert_array_equal(a.tau, b.tau)
        np.testing.assert_array_equal(a.vantage.ij, b.vantage.ij)


def test_unchanged_map_reuses_every_sweep_and_a_change_in_range_redoes_it():
    rng = np.random.default_rng(3)
    n = 64
    grid = GridSpec(0.0, 0.0, 0.5, (n, n))
    h, gnd, under = _maps(rng, n)
    p = np.zeros((n, n))
    p[10, 10] = p[50, 50] = 0.6
    cfg = AtaveConfig(max_range_m=8.0, vantage_radius_m=0.5)  # 16-cell boxes: the two do not overlap
    cache = sweep_cache()
    A.threat_tau(h, grid, p, cfg, ground_m=gnd, underside_m=under)
    s0 = dict(cache.stats)
    A.threat_tau(h, grid, p * 0.9, cfg, ground_m=gnd, underside_m=under)  # only the belief moved
    assert cache.stats["hit"] - s0["hit"] == 2 and cache.stats["full"] == s0["full"]
    h2 = h.copy()
    h2[12, 12] = 5.0  # inside the first box only
    t = A.threat_tau(h2, grid, p, cfg, ground_m=gnd, underside_m=under)
    assert cache.stats["hit"] - s0["hit"] == 3 and cache.stats["full"] - s0["full"] == 1
    ref = A.threat_tau(h2, grid, p, cfg, ground_m=gnd, underside_m=under, reuse_sweeps=False)
    np.testing.assert_array_equal(t.tau, ref.tau)


def test_cache_starts_over_on_another_grid_shape():
    rng = np.random.default_rng(0)
    c = SweepCache()
    for n in (32, 40, 32):
        h, gnd, under = _maps(rng, n)
        c.begin(h, gnd, under)
        vis = np.zeros((n, n), np.uint8)
        off = np.empty((n, n), np.float32)
        c.sweep(h, gnd, under, True, 10, 10, 1.7, 0.0, 0.5, 12.0, vis, off, False, 1)
        c.end()
        ref = np.zeros((n, n), np.uint8)
        _sweep_one(h, gnd, under, True, 10, 10, 1.7, 0.0, 0.5, 12.0, ref, off, False, 1)
        np.testing.assert_array_equal(vis, ref)
    assert c.stats == {"hit": 0, "full": 3}
