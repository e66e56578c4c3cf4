"""The objective: exact per-cell integral, exact collision check, inflation, rate field."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from encomp.errors import ConfigError, InputError
from encomp.grid import GridSpec
from planners.costs import CostConfig, inflate_blocked, polyline_cost, rate_field

G = GridSpec(0.0, 0.0, 1.0, (10, 10))


def test_straight_and_diagonal_integrals():
    rate = np.ones(G.shape)
    phi = np.zeros(G.shape)
    assert polyline_cost(np.array([[0.5, 0.5], [9.5, 0.5]]), G, rate, phi).cost == pytest.approx(9.0)
    rate[3, :] = 3.0  # crossing column i = 3 adds 2 per metre inside it
    pc = polyline_cost(np.array([[0.5, 0.5], [9.5, 0.5]]), G, rate, phi)
    assert pc.cost == pytest.approx(11.0) and pc.length_m == pytest.approx(9.0)


def test_corner_pass_through_blocked_diagonal_is_a_collision():
    rate = np.ones(G.shape)
    rate[5, 4] = np.inf  # the diagonal (0.5,0.5)->(9.5,9.5) passes exactly through its corner
    pc = polyline_cost(np.array([[0.5, 0.5], [9.5, 9.5]]), G, rate, np.zeros(G.shape))
    assert not pc.collision_free and math.isinf(pc.cost)


def test_outside_the_grid_is_a_collision():
    rate = np.ones(G.shape)
    assert not polyline_cost(np.array([[0.5, 0.5], [10.5, 0.5]]), G, rate, np.zeros(G.shape)).collision_free


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 100_000))
def test_exact_integral_matches_fine_sampling(seed):
    rng = np.random.default_rng(seed)
    rate = 1.0 + rng.random(G.shape) * 5
    phi = rng.random(G.shape)
    a, b = rng.uniform(0.01, 9.99, size=(2, 2))
    pc = polyline_cost(np.array([a, b]), G, rate, phi)
    n = 20000
    t = (np.arange(n) + 0.5) / n
    pts = a + t[:, None] * (b - a)
    ij = np.floor(pts).astype(int)
    L = float(np.linalg.norm(b - a))
    assert pc.cost == pytest.approx(rate[ij[:, 0], ij[:, 1]].mean() * L, rel=2e-3, abs=1e-6)
    assert pc.phi_cost == pytest.approx(phi[ij[:, 0], ij[:, 1]].mean() * L, rel=5e-3, abs=1e-3)
    assert pc.length_m == pytest.approx(L)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 100_000))
def test_collision_check_is_exact(seed):
    """A segment is free iff no cell it crosses (dense sampling) is blocked."""
    rng = np.random.default_rng(seed)
    rate = np.where(rng.random(G.shape) < 0.15, np.inf, 1.0)
    a, b = rng.uniform(0.01, 9.99, size=(2, 2))
    pc = polyline_cost(np.array([a, b]), G, rate, np.zeros(G.shape))
    t = np.linspace(0, 1, 40001)
    ij = np.floor(a + t[:, None] * (b - a)).astype(int)
    sampled_free = bool(np.all(np.isfinite(rate[ij[:, 0], ij[:, 1]])))
    if sampled_free:
        # the exact check may only be stricter at exact corner passes (measure zero)
        assert pc.collision_free
    else:
        assert not pc.collision_free


def test_inflation_and_rate_field():
    obst = np.zeros((9, 9), bool)
    obst[4, 4] = True
    b = inflate_blocked(obst, 0.5, 0.33)  # 0.33 + 0.25 > 0.5: 4-neighbours blocked, diagonals (0.71) not
    assert b[4, 4] and b[3, 4] and b[4, 5] and not b[3, 3] and b.sum() == 5
    assert np.array_equal(inflate_blocked(obst, 0.5, 0.0), obst)
    cfg = CostConfig(length_weight=1.0, phi_weight=10.0, unknown_phi=0.5)
    phi = np.zeros((9, 9))
    phi[0, 0] = np.nan
    phi[1, 1] = np.inf
    r = rate_field(phi, b, cfg)
    assert r[0, 0] == pytest.approx(6.0) and math.isinf(r[1, 1]) and math.isinf(r[4, 4]) and r[8, 8] == 1.0
    with pytest.raises(InputError, match="phi"):
        rate_field(-np.ones((9, 9)), b, cfg)
    with pytest.raises(InputError, match="shape"):
        rate_field(np.zeros((3, 3)), b, cfg)
    with pytest.raises(ConfigError, match="both 0"):
        CostConfig(length_weight=0.0, phi_weight=0.0)
