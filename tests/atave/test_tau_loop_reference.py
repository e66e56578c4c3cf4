"""threat_tau's lazy vantage loop (sweep reuse, the memoized map median, the minimum tracked
through its cell, the numba folds) gives what the plain loop gives, bit for bit."""
import math

import numpy as np
import pytest

from encomp.atave import AtaveConfig, threat_tau, vantage_weights, viewshed_many
from encomp.grid import GridSpec


def _reference_tau(h, gnd, under, grid, p, config):
    """The loop as first written, in numpy: τ.min() recomputed, every viewshed computed afresh
    (:func:`viewshed_many`), the late check and the fold over the range box as array operations."""
    noisy = config.combine == "noisy_or"
    w = vantage_weights(p, grid, config)
    nx, ny = grid.shape
    tau = np.zeros(grid.shape)
    rb = int(math.floor(config.max_range_m / grid.resolution_m))
    sup = int(math.ceil(2.0 * config.vantage_radius_m / grid.resolution_m))
    queue = w.copy()
    chosen = []
    global_min = 0.0
    n_considered = n_skipped = 0
    while len(chosen) < config.max_vantage_points:
        c = int(np.argmax(queue))
        i, j = divmod(c, ny)
        wc = float(queue[i, j])
        if wc < config.min_vantage_probability or wc <= 0.0 or (not noisy and wc <= global_min):
            break
        n_considered += 1
        box = (slice(max(0, i - rb), min(nx - 1, i + rb) + 1), slice(max(0, j - rb), min(ny - 1, j + rb) + 1))
        if not noisy and not (tau[box] < wc).any():
            n_skipped += 1
            queue[i, j] = -1.0
            continue
        queue[max(0, i - sup): i + sup + 1, max(0, j - sup): j + sup + 1] = -1.0
        vis = viewshed_many(h, grid, grid.cell_to_world(np.array([[i, j]])), config.eye_height_m,
                            config.target_height_m, config.max_range_m, ground_m=gnd, underside_m=under)[0]
        t = tau[box]
        tau[box] = np.where(vis[box], 1.0 - (1.0 - t) * (1.0 - wc), t) if noisy else \
            np.where(vis[box] & (wc > t), wc, t)
        chosen.append((i, j))
        if not noisy:
            global_min = float(tau.min())
    return tau, np.array(chosen, dtype=np.int64).reshape(-1, 2), (n_considered, n_skipped)


def _check(h, gnd, under, grid, p, cfg):
    got = threat_tau(h, grid, p, cfg, ground_m=gnd, underside_m=under)
    tau, ij, counts = _reference_tau(h, gnd, under, grid, p, cfg)
    np.testing.assert_array_equal(got.tau.view(np.uint64), tau.view(np.uint64))
    np.testing.assert_array_equal(got.vantage.ij, ij)
    assert (got.vantage.n_considered, got.vantage.n_skipped) == counts
    return got


@pytest.mark.parametrize("combine", ["max", "noisy_or"])
@pytest.mark.parametrize("seed", range(3))
def test_threat_tau_equals_the_plain_loop_over_map_changes(seed, combine):
    rng = np.random.default_rng(seed)
    n = 56
    grid = GridSpec(0.0, 0.0, 0.5, (n, n))
    gnd = rng.normal(0.0, 0.2, (n, n))
    h = gnd + np.where(rng.random((n, n)) < 0.2, rng.uniform(0.5, 4.0, (n, n)), 0.0)
    under = np.where(rng.random((n, n)) < 0.05, gnd + 1.5, np.nan)
    h = np.where(under == under, np.maximum(h, gnd + 3.0), h)
    unknown = rng.random((n, n)) < 0.4
    h[unknown] = gnd[unknown] = under[unknown] = np.nan
    p = np.zeros((n, n))
    for i, j in rng.integers(0, n, (10, 2)):
        p[i, j] = rng.uniform(0.05, 0.9)
    # few vantage points and a short range: τ's minimum rises above 0, so the loop stops on it
    cfg = AtaveConfig(max_range_m=float(rng.uniform(8.0, 20.0)), vantage_radius_m=0.5, max_vantage_points=10,
                      combine=combine)
    for step in range(5):
        if step % 2:
            for _ in range(30):
                i, j = rng.integers(0, n, 2)
                h[i, j] = rng.uniform(0.0, 3.0)
                gnd[i, j] = min(h[i, j], 0.0)
        _check(h, gnd, under, grid, p, cfg)


def test_the_minimum_rises_when_its_cell_is_seen_and_the_loop_stops_on_it():
    n = 40
    grid = GridSpec(0.0, 0.0, 0.5, (n, n))
    gnd = np.zeros((n, n))
    h = gnd.copy()  # open ground: each vantage point sees its whole range disk
    under = np.full((n, n), np.nan)
    p = np.zeros((n, n))
    p[5, 20], p[34, 20], p[5, 5], p[34, 34] = 0.9, 0.6, 0.3, 0.2
    # 13 m = 26 cells: neither disk covers the map, the two together do
    cfg = AtaveConfig(max_range_m=13.0, vantage_radius_m=0.5, max_vantage_points=8)
    got = _check(h, gnd, under, grid, p, cfg)
    assert got.tau.min() > 0  # the minimum left 0 with the second vantage point ...
    assert got.vantage.n_considered == 2 and got.vantage.n_skipped == 0  # ... and the loop stopped on it


def test_one_pass_layer_checks_name_the_bad_cell():
    from encomp.errors import InputError

    n = 12
    grid = GridSpec(0.0, 0.0, 0.5, (n, n))
    h = np.zeros((n, n))
    p = np.zeros((n, n))
    p[3, 3] = 0.5
    bad = h.copy()
    bad[4, 7] = -np.inf
    with pytest.raises(InputError, match=r"height_m must be finite or NaN.*\(4, 7\)"):
        threat_tau(bad, grid, p)
    under = np.full((n, n), np.nan)
    under[2, 9] = np.inf
    with pytest.raises(InputError, match=r"underside_m must be finite or NaN.*\(2, 9\)"):
        threat_tau(h, grid, p, ground_m=h, underside_m=under)
    g = np.full((n, n), np.nan)
    with pytest.raises(InputError, match="ground_m is NaN .*everywhere"):
        threat_tau(h, grid, p, ground_m=g)
