"""OMPL roadmap candidates: φ changes the paths, validity, diversity, warm reuse, bad input."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from encomp.errors import ConfigError, GridError, InputError
from encomp.grid import GridSpec
from planners import PlanStatus, grid_optimal
from planners.candidates import MAX_SEARCHES, CandidateConfig, CandidateGenerator
from planners.costs import CostConfig, inflate_blocked, polyline_cost, rate_field
from planners.roadmap import polyline_hausdorff

G = GridSpec(0.0, 0.0, 0.5, (80, 80))  # 40 m × 40 m
START = (3.0, 20.0)
GOAL = (37.0, 20.0)


def _gen(k=8, nodes=600, **kw):
    return CandidateGenerator(CandidateConfig(k=k, roadmap_nodes=nodes, time_budget_s=5.0, **kw),
                              np.random.default_rng(1))


def _free():
    return np.zeros(G.shape, dtype=bool)


def test_phi_changes_the_paths_ompl_returns():
    """A band of high φ across the straight line pushes every candidate around it."""
    X, Y = G.cell_centers()
    phi = np.where((np.abs(X - 20.0) < 3.0) & (Y > 8.0), 1.0, 0.0)  # exposed band, gap at y < 8
    flat = _gen().generate(G, np.zeros(G.shape), _free(), START, GOAL)
    band = _gen().generate(G, phi, _free(), START, GOAL)
    assert flat.status is PlanStatus.OK and band.status is PlanStatus.OK
    # without φ the best path is nearly straight, through the band region
    best_flat = flat.candidates[0].points_m
    assert flat.candidates[0].length_m < 34.0 * 1.03
    cc = CostConfig()
    rate = rate_field(phi, _free(), cc)
    assert polyline_cost(best_flat, G, rate, phi).phi_cost > 1.0
    # with φ the best candidate avoids the band by going through the gap
    best = band.candidates[0]
    assert best.phi_cost < 0.5
    assert np.min(best.points_m[:, 1]) < 9.0
    assert polyline_hausdorff(best_flat, best.points_m) > 5.0


def test_candidates_valid_distinct_sorted_and_near_grid_optimum():
    rng = np.random.default_rng(4)
    obstacle = _free()
    for _ in range(10):
        i, j = rng.integers(10, 70, 2)
        obstacle[i:i + 6, j:j + 4] = True
    X, Y = G.cell_centers()
    phi = np.exp(-((X - 20) ** 2 + (Y - 25) ** 2) / (2 * 8.0 ** 2))
    cc = CostConfig()
    blocked = inflate_blocked(obstacle, G.resolution_m, cc.robot_radius_m)
    blocked[G.world_to_cell(START)[0], G.world_to_cell(START)[1]] = False
    blocked[G.world_to_cell(GOAL)[0], G.world_to_cell(GOAL)[1]] = False
    cs = _gen(k=8, nodes=800).generate(G, phi, blocked, START, GOAL)
    assert cs.status is PlanStatus.OK and len(cs.candidates) >= 6
    rate = rate_field(phi, blocked, cc)
    costs = [c.cost for c in cs.candidates]
    assert costs == sorted(costs)
    for c in cs.candidates:
        assert c.valid
        assert np.allclose(c.points_m[0], START) and np.allclose(c.points_m[-1], GOAL)
        pc = polyline_cost(c.points_m, G, rate, phi)
        assert pc.collision_free
        assert pc.cost == pytest.approx(c.cost, rel=0.02)
    for a, b in itertools.combinations(cs.candidates, 2):
        assert polyline_hausdorff(a.points_m, b.points_m) >= 1.0 - 1e-9
    ref = grid_optimal(cc.phi_weight * phi, START, GOAL, grid=G, free_mask=~blocked)
    ref_j = polyline_cost(ref.points_m, G, rate, phi).cost
    assert cs.candidates[0].cost <= 1.10 * ref_j


def test_warm_replan_reuses_roadmap():
    gen = _gen(k=4)
    a = gen.generate(G, np.zeros(G.shape), _free(), START, GOAL)
    b = gen.generate(G, np.zeros(G.shape), _free(), (5.0, 5.0), (35.0, 35.0))
    assert a.cold and not b.cold and b.status is PlanStatus.OK
    gen.reset()
    assert gen.generate(G, np.zeros(G.shape), _free(), START, GOAL).cold


def test_goal_in_obstacle_snaps_to_nearest_free_cell():
    blocked = _free()
    blocked[70:76, 36:44] = True
    cs = _gen(k=2).generate(G, None, blocked, START, GOAL)  # GOAL (37, 20) is cell (74, 40)
    assert cs.status is PlanStatus.OK_SNAPPED
    gc = G.world_to_cell(cs.goal_used)
    assert not blocked[gc[0], gc[1]]
    assert np.hypot(*(cs.goal_used - np.array(GOAL))) <= 1.6
    assert np.allclose(cs.candidates[0].points_m[-1], cs.goal_used)


def test_start_in_obstacle_escapes():
    blocked = _free()
    blocked[4:8, 38:42] = True  # START (3, 20) is cell (6, 40)
    cs = _gen(k=2).generate(G, None, blocked, START, GOAL)
    assert cs.status is PlanStatus.OK_SNAPPED
    p = cs.candidates[0].points_m
    assert np.allclose(p[0], START) and np.allclose(p[1], cs.start_used)
    sc = G.world_to_cell(cs.start_used)
    assert not blocked[sc[0], sc[1]]


def test_unreachable_goal_and_outside_map_statuses():
    blocked = _free()
    blocked[40:42, :] = True  # wall across the map
    cs = _gen(k=2).generate(G, None, blocked, START, GOAL)
    assert cs.status is PlanStatus.GOAL_UNREACHABLE and cs.candidates == ()
    assert _gen().generate(G, None, _free(), START, (41.0, 20.0)).status is PlanStatus.GOAL_OUTSIDE_MAP
    assert _gen().generate(G, None, _free(), (-1.0, 20.0), GOAL).status is PlanStatus.START_OUTSIDE_MAP
    every = np.ones(G.shape, bool)
    assert _gen().generate(G, None, every, START, GOAL).status is PlanStatus.START_BLOCKED


def test_zero_time_budget_is_a_status():
    cs = _gen().generate(G, None, _free(), START, GOAL, time_budget_s=0.0)
    assert cs.status is PlanStatus.NO_CANDIDATES_IN_BUDGET and cs.candidates == ()
    with pytest.raises(InputError, match="time_budget_s"):
        _gen().generate(G, None, _free(), START, GOAL, time_budget_s=-1.0)
    with pytest.raises(ConfigError, match="time_budget_s"):
        CandidateConfig(time_budget_s=0.0)


def test_nan_phi_uses_unknown_phi_and_negative_phi_raises():
    X, _ = G.cell_centers()
    phi = np.zeros(G.shape)
    phi[(X > 15) & (X < 25)] = np.nan  # unobserved band: pessimistic unknown_phi = 1
    cs = _gen(k=2).generate(G, phi, _free(), START, GOAL)
    assert cs.status is PlanStatus.OK
    assert cs.candidates[0].phi_cost == pytest.approx(10.0, rel=0.1)  # crosses 10 m of unknown
    with pytest.raises(InputError, match="phi"):
        _gen().generate(G, -np.ones(G.shape), _free(), START, GOAL)
    with pytest.raises(GridError, match="blocked"):
        _gen().generate(G, None, np.zeros((3, 3), bool), START, GOAL)
    with pytest.raises(InputError, match="goal_xy"):
        _gen().generate(G, None, _free(), START, (np.nan, 1.0))


def test_config_validation():
    with pytest.raises(ConfigError, match="CandidateConfig.k must be a positive int, got 0"):
        CandidateConfig(k=0)
    with pytest.raises(ConfigError, match="robot_radius_m"):
        CostConfig(robot_radius_m=-0.1)
    with pytest.raises(ConfigError, match=f"CandidateConfig.k must be <= {MAX_SEARCHES}"):
        CandidateConfig(k=MAX_SEARCHES + 1)
