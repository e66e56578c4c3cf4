"""τ, ρ, φ: Proposition V.1, monotonicity, lazy vantage points, readings, bad input."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from encomp.atave import (
    AtaveConfig, KnownThreat, ThreatBelief, assess, goal_weight, phi, rho, threat_tau, viewshed_many,
)
from encomp.atave.assess import GAMMA
from encomp.errors import ConfigError, GridError, InputError
from encomp.grid import GridSpec
from encomp.maps import MultiMap

S = GridSpec(0.0, 0.0, 1.0, (7, 7))
EXHAUSTIVE = AtaveConfig(max_range_m=20.0, vantage_radius_m=0.0, max_vantage_points=49,
                         min_vantage_probability=0.0)

probs = arrays(np.float64, S.shape, elements=st.floats(0.0, 1.0))
heights = arrays(np.float64, S.shape, elements=st.floats(0.0, 3.0))


def _brute_tau(h, p, cfg):
    obs = S.cell_to_world(np.argwhere(np.ones(S.shape, bool)).astype(float))
    v = viewshed_many(h, S, obs, cfg.eye_height_m, cfg.target_height_m, cfg.max_range_m)
    return (v * p.ravel()[:, None, None]).max(axis=0)


@settings(max_examples=30, deadline=None)
@given(h=heights, p=probs)
def test_lazy_tau_equals_max_over_all_vantage_points(h, p):
    t = threat_tau(h, S, p, EXHAUSTIVE)
    np.testing.assert_allclose(t.tau, _brute_tau(h, p, EXHAUSTIVE))
    assert t.vantage.n_considered <= 49 and len(t.vantage.weight) <= 49


@settings(max_examples=30, deadline=None)
@given(h=heights, p=probs, dp=probs)
def test_tau_non_decreasing_in_belief(h, p, dp):
    p2 = np.clip(p + dp, 0.0, 1.0)
    a = threat_tau(h, S, p, EXHAUSTIVE).tau
    b = threat_tau(h, S, p2, EXHAUSTIVE).tau
    assert (b >= a - 1e-12).all()


@settings(max_examples=50, deadline=None)
@given(r=probs, c=probs, gd=probs, mode=st.sampled_from(["distance", "proximity", "uniform"]))
def test_proposition_v1(r, c, gd, mode):
    """High-threat, low-cover cells cost more than covered ones; φ = 0 under full cover."""
    cfg = AtaveConfig(goal_weighting=mode)
    mg = goal_weight(gd, S, cfg)
    f = phi(r, c, mg, S)
    assert (f >= 0).all() and (f <= 1).all()
    full = c.copy()
    full[::2] = 1.0
    f_full = phi(r, full, mg, S)
    assert (f_full[::2] == 0).all()  # φ = 0 where cover = 1
    # φ is non-decreasing in ρ and non-increasing in cover, cell by cell
    assert (phi(np.minimum(r + 0.1, 1), c, mg, S) >= f).all()
    assert (phi(r, np.minimum(c + 0.1, 1), mg, S) <= f).all()
    # the proposition: φ_max (ρ_max, no cover, M_g max) > φ_min = 0 (full cover), if ρ_max > 0 and M_g > 0
    if r.max() * mg.min() > 1e-200:  # (tinier products underflow to 0 in φ's arithmetic)
        k = np.unravel_index(np.argmax(r), S.shape)
        f0 = phi(r, np.zeros(S.shape), mg, S)
        assert f0[k] > phi(r, np.ones(S.shape), mg, S).max() == 0.0


def test_lazy_vantage_points_only_as_many_as_needed():
    g = GridSpec(0.0, 0.0, 0.5, (80, 80))
    h = np.zeros(g.shape)
    b = ThreatBelief.from_prior(g, [KnownThreat((20.0, 20.0), 0.3, 1.0)])
    cfg = AtaveConfig(max_vantage_points=8, vantage_radius_m=1.0)
    t = threat_tau(h, g, b.p, cfg)
    assert len(t.vantage.weight) == 1  # one sharp threat: one line-of-sight pass
    assert t.vantage.weight[0] > 0.9
    np.testing.assert_allclose(t.vantage.xy_m[0], [20.25, 20.25], atol=0.5)
    # three threats, the bound caps the passes
    b3 = ThreatBelief.from_prior(g, [KnownThreat(xy, 2.0, 1.0) for xy in ((5, 5), (20, 30), (35, 10))])
    t3 = threat_tau(h, g, b3.p, AtaveConfig(max_vantage_points=5, min_vantage_probability=0.0))
    assert len(t3.vantage.weight) <= 5
    assert np.all(np.diff(t3.vantage.weight) <= 0)  # priority order


def test_late_check_skips_vantage_points_that_cannot_raise_tau():
    h = np.zeros(S.shape)
    p = np.zeros(S.shape)
    p[3, 3] = 0.9
    p[3, 4] = 0.5  # sees the same (flat) map with a lower weight
    t = threat_tau(h, S, p, EXHAUSTIVE)
    assert len(t.vantage.weight) == 1
    assert t.vantage.n_skipped == 0  # stopped globally: 0.5 <= min(τ) = 0.9
    np.testing.assert_allclose(t.tau, 0.9)


def test_rho_is_the_discounted_field_over_every_cell():
    g = GridSpec(0.0, 0.0, 1.0, (20, 5))
    tau = np.full(g.shape, 0.5)
    traj = np.stack([np.arange(20) + 0.5, np.full(20, 2.5)], 1)
    np.testing.assert_array_equal(rho(tau, g, None), tau)
    np.testing.assert_array_equal(rho(tau, g, traj), tau)  # static threats: ρ = τ, on and off the path
    # predicted τ: steps 3.. see 1.0 everywhere, so ρ = max(0.1, γ³ · 1.0) on every cell
    taus = np.stack([np.full(g.shape, 0.1), np.ones(g.shape)])
    idx = (np.arange(20) >= 3).astype(int)
    np.testing.assert_allclose(rho(taus, g, traj, tau_index=idx), GAMMA ** 3)
    taus = np.stack([np.full(g.shape, 0.9), np.ones(g.shape)])
    idx = (np.arange(20) >= 19).astype(int)  # the last step only: γ^19 · 1.0 < 0.9
    np.testing.assert_allclose(rho(taus, g, traj, tau_index=idx), 0.9)


def test_assess_layers_and_cover_choice():
    g = GridSpec(0.0, 0.0, 1.0, (30, 30))
    h = np.zeros(g.shape)
    h[15, 5:25] = 4.0
    cover = np.zeros(g.shape)
    cover[15, 5:25] = 1.0
    shelter = np.zeros(g.shape)
    shelter[14:17, 5:25] = 0.8
    gd = np.linspace(0, 1, 30)[:, None] * np.ones((1, 30))
    mm = MultiMap(g, {"height": h, "cover": cover, "shelter": shelter, "goal_dist": gd})
    b = ThreatBelief.from_prior(g, [KnownThreat((5.0, 15.0), 0.3, 1.0)])
    r = assess(mm, b.p)
    assert r.tau[5, 15] > 0.9 and r.tau[25, 15] == 0.0  # behind the wall: hidden
    assert (r.phi[15, 5:25] == 0).all()
    rs = assess(mm, b.p, config=AtaveConfig(cover_layer="shelter"))
    np.testing.assert_allclose(rs.phi[14, 10], r.phi[14, 10] * 0.2)
    assert r.as_multimap()["phi"].shape == g.shape
    with pytest.raises(InputError, match="'shelter' layer"):
        assess(MultiMap(g, {"height": h}), b.p, config=AtaveConfig(cover_layer="shelter"))


def test_bad_input():
    h = np.zeros(S.shape)
    with pytest.raises(InputError, match=r"p must be in \[0, 1\], got 1.2 at cell \(0, 0\)"):
        threat_tau(h, S, np.full(S.shape, 1.2))
    with pytest.raises(GridError, match=r"p has shape \(3, 3\)"):
        threat_tau(h, S, np.zeros((3, 3)))
    with pytest.raises(InputError, match=r"cover must be in \[0, 1\] or NaN, got -1"):
        phi(np.zeros(S.shape), np.full(S.shape, -1.0), None, S)
    with pytest.raises(ConfigError, match="max_range_m must be > 0, got 0"):
        AtaveConfig(max_range_m=0)
    with pytest.raises(ConfigError, match="combine must be one of"):
        AtaveConfig(combine="sideways")
    with pytest.raises(InputError, match="trajectory_xy"):
        rho(np.zeros(S.shape), S, np.zeros((0, 2)))
    with pytest.raises(InputError, match="'height' layer"):
        assess(MultiMap(S, {}), np.zeros(S.shape))


def test_moving_threat_spreads_exposure_along_the_trajectory():
    from encomp.atave import ThreatBeliefConfig, assess_moving

    g = GridSpec(0.0, 0.0, 1.0, (40, 20))
    h = np.zeros(g.shape)
    h[20, :] = 5.0  # wall; the threat starts on the west side of it
    b = ThreatBelief.from_prior(g, [KnownThreat((15.0, 10.0), 0.5, 1.0)],
                                ThreatBeliefConfig(threat_speed_mps=3.0, background_density_per_m2=0.0))
    mm = MultiMap(g, {"height": h})
    traj = np.stack([np.linspace(25.5, 38.5, 14), np.full(14, 10.5)], 1)  # east of the wall
    times = np.linspace(0.0, 13.0, 14)
    cfg = AtaveConfig(max_range_m=40.0, vantage_radius_m=0.0, min_vantage_probability=1e-4,
                      max_vantage_points=800)
    static = assess(mm, b.p, traj, cfg)
    moving = assess_moving(mm, b, traj, times, cfg, prediction_step_s=2.0, max_predictions=4)
    east = slice(21, None)  # the cells east of the wall, where the trajectory runs
    assert static.rho[east].max() == 0.0  # the wall hides the east side from the threat's start
    assert moving.rho[east].max() > 0.0   # the predicted belief reaches the east side: exposure appears
    with pytest.raises(InputError, match="times_s"):
        assess_moving(mm, b, traj, times[::-1], cfg)


def test_belief_on_another_grid_is_a_grid_error():
    g1 = GridSpec(0.0, 0.0, 1.0, (10, 10))
    g2 = GridSpec(5.0, 0.0, 1.0, (10, 10))
    b = ThreatBelief.from_prior(g2, [KnownThreat((7.0, 5.0), 1.0, 1.0)])
    with pytest.raises(GridError, match="belief grid"):
        assess(MultiMap(g1, {"height": np.zeros(g1.shape)}), b)
    r = assess(MultiMap(g2, {"height": np.zeros(g2.shape)}), b)
    np.testing.assert_allclose(r.belief, b.p)


def test_assess_phi_matches_the_public_functions_and_rejects_bad_layers():
    g = GridSpec(0.0, 0.0, 1.0, (12, 9))
    rng = np.random.default_rng(4)
    cover = rng.random(g.shape)
    cover[2, 3] = np.nan
    gd = rng.random(g.shape)
    gd[5, 5] = np.nan
    mm = MultiMap(g, {"height": rng.random(g.shape), "cover": cover, "goal_dist": gd})
    p = ThreatBelief.from_prior(g, [KnownThreat((4.0, 4.0), 1.0, 1.0)]).p
    for mode in ("distance", "proximity", "uniform"):
        cfg = AtaveConfig(goal_weighting=mode)
        r = assess(mm, p, config=cfg)
        mg = goal_weight(gd, g, cfg)
        np.testing.assert_allclose(r.goal_weight, mg)
        np.testing.assert_allclose(r.phi, phi(r.rho, cover, mg, g))
    bad = cover.copy()
    bad[7, 1] = 1.5
    with pytest.raises(InputError, match=r"maps\['cover'\] must be in \[0, 1\] or NaN, got 1.5 at cell \(7, 1\)"):
        assess(mm.with_layers(cover=bad), p)
    with pytest.raises(InputError, match=r"maps\['goal_dist'\].*-2.0"):
        assess(mm.with_layers(goal_dist=np.full(g.shape, -2.0)), p)


@settings(max_examples=25, deadline=None)
@given(p=arrays(np.float64, (9, 6), elements=st.floats(0.0, 0.2)), r=st.floats(0.0, 3.0))
def test_vantage_weights_are_clipped_window_sums(p, r):
    from scipy.ndimage import uniform_filter

    from encomp.atave import vantage_weights

    g = GridSpec(0.0, 0.0, 1.0, (9, 6))
    k = int(round(r))
    ref = np.clip(uniform_filter(p, size=2 * k + 1, mode="constant") * (2 * k + 1) ** 2, 0, 1)
    np.testing.assert_allclose(vantage_weights(p, g, AtaveConfig(vantage_radius_m=r)), ref, atol=1e-12)
