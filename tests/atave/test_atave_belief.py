"""Threat belief: prior, Bayes update (paper special case), negative information, motion."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from encomp.atave import KnownThreat, ThreatBelief, ThreatBeliefConfig, ThreatObservation
from encomp.errors import ConfigError, GridError, InputError
from encomp.grid import GridSpec

G = GridSpec(0.0, 0.0, 0.5, (40, 40))  # 20 m x 20 m


def test_prior_sums_to_known_plus_background():
    cfg = ThreatBeliefConfig(background_density_per_m2=1e-3)
    b = ThreatBelief.from_prior(G, [KnownThreat((10.0, 10.0), 1.0, 0.8), KnownThreat((3.0, 15.0), 0.5, 1.0)], cfg)
    # interior Gaussians: almost all their mass is on the map
    assert b.expected_count == pytest.approx(0.8 + 1.0 + 1e-3 * 400.0, abs=1e-3)
    assert (b.p >= 0).all() and (b.p <= 1).all()
    X, Y = G.cell_centers()
    for (x, y), pk, sg in (((10.0, 10.0), 0.8, 1.0), ((3.0, 15.0), 1.0, 0.5)):
        r2 = (X - x) ** 2 + (Y - y) ** 2
        inner = b.intensity[r2 <= (3 * sg) ** 2].sum() - 1e-3 * 0.25 * (r2 <= (3 * sg) ** 2).sum()
        assert inner == pytest.approx(pk * (1 - math.exp(-4.5)), abs=0.03)


def test_paper_normalized_update_is_the_special_case():
    cfg = ThreatBeliefConfig(background_density_per_m2=0.0, detection_probability=1.0,
                             false_alarm_density_per_m2=1e-300, detection_sigma_m=1.5)
    b = ThreatBelief.from_prior(G, [KnownThreat((8.0, 9.0), 3.0, 1.0)], cfg)
    b = ThreatBelief(G, b.intensity / b.intensity.sum(), cfg)
    obs = ThreatObservation(np.ones(G.shape), np.array([[11.0, 8.0]]))
    phd = b.updated(obs)
    paper = b.updated(obs, normalized=True)
    # the paper: p_t(c) = p_{t-1}(c) p(o|c) / sum_j p_{t-1}(c_j) p(o|c_j)
    X, Y = G.cell_centers()
    lik = np.exp(-0.5 * ((X - 11.0) ** 2 + (Y - 8.0) ** 2) / 1.5 ** 2)
    ref = b.intensity * lik / (b.intensity * lik).sum()
    np.testing.assert_allclose(paper.intensity, ref, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(phd.intensity, ref, rtol=1e-9, atol=1e-15)
    assert phd.expected_count == pytest.approx(1.0)


def test_negative_information_only_where_seen():
    cfg = ThreatBeliefConfig(detection_probability=0.8)
    b = ThreatBelief.from_probabilities(G, np.full(G.shape, 0.1), cfg)
    seen = np.zeros(G.shape)
    seen[:20] = 1.0
    seen[20:25] = 0.5
    a = b.updated(ThreatObservation(seen))
    np.testing.assert_allclose(a.p[:20], 0.1 * 0.2)
    np.testing.assert_allclose(a.p[20:25], 0.1 * 0.6)
    np.testing.assert_allclose(a.p[25:], 0.1)


def test_false_alarm_density_weakens_a_detection():
    obs = ThreatObservation(np.ones(G.shape), np.array([[5.0, 5.0]]))
    gains = []
    for kappa in (1e-5, 1e-2):
        cfg = ThreatBeliefConfig(background_density_per_m2=1e-3, false_alarm_density_per_m2=kappa)
        b = ThreatBelief.from_prior(G, [], cfg)
        gains.append(b.updated(obs).expected_count - b.expected_count)
    assert gains[0] > 0.5 > gains[1]


def test_threat_seen_repeatedly_converges_to_its_cell():
    rng = np.random.default_rng(7)
    cfg = ThreatBeliefConfig(detection_sigma_m=1.0, detection_probability=0.9)
    truth = np.array([12.3, 6.8])
    b = ThreatBelief.from_prior(G, [KnownThreat((10.0, 8.0), 4.0, 1.0)], cfg)
    for _ in range(60):
        z = truth + rng.normal(0, 1.0, 2)
        b = b.updated(ThreatObservation(np.ones(G.shape), z[None]))
    cell = tuple(G.world_to_cell(truth))
    X, Y = G.cell_centers()
    near = np.hypot(X - truth[0], Y - truth[1]) <= 0.75
    assert np.unravel_index(np.argmax(b.p), G.shape) == cell
    assert b.intensity[near].sum() >= 0.9 * b.expected_count
    assert b.expected_count == pytest.approx(1.0 / 0.9, rel=0.05)  # PHD steady state: 1 / P_d


def test_two_threats_at_once():
    cfg = ThreatBeliefConfig(detection_sigma_m=0.7)
    b = ThreatBelief.from_prior(G, [], cfg)
    rng = np.random.default_rng(1)
    t1, t2 = np.array([4.0, 4.0]), np.array([15.0, 14.0])
    for _ in range(20):
        z = np.stack([t1 + rng.normal(0, 0.7, 2), t2 + rng.normal(0, 0.7, 2)])
        b = b.updated(ThreatObservation(np.ones(G.shape), z))
    X, Y = G.cell_centers()
    for t in (t1, t2):
        assert b.intensity[np.hypot(X - t[0], Y - t[1]) <= 1.5].sum() == pytest.approx(1.11, abs=0.1)


def test_motion_spreads_and_forgets():
    cfg = ThreatBeliefConfig(threat_speed_mps=1.0, background_density_per_m2=0.0)
    b = ThreatBelief.from_prior(G, [KnownThreat((10.0, 10.0), 0.3, 1.0)], cfg)
    m = b.predicted(2.0)
    assert m.expected_count == pytest.approx(b.expected_count, rel=1e-3)  # mass moves, is not lost
    assert m.p.max() < 0.2 * b.p.max()
    cfg2 = ThreatBeliefConfig(forget_time_s=10.0, background_density_per_m2=4e-3)
    z = ThreatBelief.from_probabilities(G, np.zeros(G.shape), cfg2).predicted(10.0)
    np.testing.assert_allclose(z.p, (1 - math.exp(-1)) * 4e-3 * 0.25)


@settings(max_examples=30, deadline=None)
@given(p=arrays(np.float64, (8, 8), elements=st.floats(0.0, 1.0)),
       seen=arrays(np.float64, (8, 8), elements=st.floats(0.0, 1.0)),
       det=st.lists(st.tuples(st.floats(-2, 10), st.floats(-2, 10)), max_size=4),
       pd=st.floats(0.0, 1.0), kappa=st.floats(1e-6, 10.0), dt=st.floats(0.0, 5.0))
def test_belief_stays_a_probability(p, seen, det, pd, kappa, dt):
    g = GridSpec(0.0, 0.0, 1.0, (8, 8))
    cfg = ThreatBeliefConfig(detection_probability=pd, false_alarm_density_per_m2=kappa,
                             threat_speed_mps=0.5, forget_time_s=20.0)
    b = ThreatBelief.from_probabilities(g, p, cfg)
    d = np.array(det, dtype=float).reshape(-1, 2)
    b2 = b.updated(ThreatObservation(seen, d)).predicted(dt)
    assert np.all(np.isfinite(b2.p)) and (b2.p >= 0).all() and (b2.p <= 1).all()
    # every detection adds at most one expected threat
    assert b.updated(ThreatObservation(seen, d)).expected_count <= b.expected_count + len(d) + 1e-9


def test_bad_input():
    with pytest.raises(InputError, match=r"p must be probabilities in \[0, 1\], got 1.5 at cell \(0, 0\)"):
        ThreatBelief.from_probabilities(G, np.full(G.shape, 1.5))
    with pytest.raises(InputError, match=r"seen must be in \[0, 1\], got -0.1"):
        ThreatObservation(np.full(G.shape, -0.1))
    with pytest.raises(GridError, match=r"obs.seen has shape \(3, 3\)"):
        ThreatBelief.from_prior(G).updated(ThreatObservation(np.zeros((3, 3))))
    with pytest.raises(ConfigError, match="detection_probability must be in"):
        ThreatBeliefConfig(detection_probability=1.2)
    with pytest.raises(ConfigError, match="false_alarm_density_per_m2 must be > 0"):
        ThreatBeliefConfig(false_alarm_density_per_m2=0.0)
    with pytest.raises(InputError, match="KnownThreat.probability"):
        KnownThreat((1.0, 1.0), 1.0, 2.0)
    with pytest.raises(InputError, match="dt_s"):
        ThreatBelief.from_prior(G).predicted(-1.0)
    with pytest.raises(InputError, match="exactly one detection"):
        ThreatBelief.from_prior(G).updated(ThreatObservation(np.ones(G.shape)), normalized=True)


def test_observation_from_the_robots_own_viewshed():
    g = GridSpec(0.0, 0.0, 1.0, (30, 10))
    h = np.zeros(g.shape)
    h[15, :] = 4.0  # a wall the robot cannot see past
    obs = ThreatObservation.from_robot_view(h, g, (3.5, 5.5), sensor_height_m=0.6, threat_height_m=1.7)
    assert obs.seen[:15].all() and not obs.seen[16:].any()
    b = ThreatBelief.from_probabilities(g, np.full(g.shape, 0.2), ThreatBeliefConfig(detection_probability=0.9))
    a = b.updated(obs)
    np.testing.assert_allclose(a.p[:15], 0.02)
    np.testing.assert_allclose(a.p[16:], 0.2)  # behind the wall: no information
