"""Contract test over every registered planner, plus the registry itself."""
from __future__ import annotations

import numpy as np
import pytest

from encomp.errors import ConfigError, InputError
from encomp.geometry import Pose2
from encomp.grid import GridSpec
from encomp.maps import MultiMap
from planners import PlanStatus, registry
from planners.candidates import CandidateConfig
from planners.costs import inflate_blocked, polyline_cost, rate_field
from planners.registry import PlannerConfig, RankState

G = GridSpec(0.0, 0.0, 0.5, (60, 60))  # 30 m × 30 m
START = Pose2(2.0, 15.0, 0.0)
GOAL = np.array([28.0, 15.0])
CFG = PlannerConfig(candidates=CandidateConfig(k=6, roadmap_nodes=500, time_budget_s=5.0))


def _maps(obstacle=None, phi=None, with_phi=True):
    X, Y = G.cell_centers()
    if obstacle is None:
        obstacle = np.zeros(G.shape, bool)
        obstacle[28:32, 20:40] = True  # a wall segment
    if phi is None:
        phi = np.where(Y > 12.0, 0.8, 0.0) * (obstacle == 0)
    layers = {
        "traversable": (~obstacle).astype(float),
        "cover": obstacle.astype(float),
        "shelter": np.clip(1.0 - np.abs(X - 15.0) / 5.0, 0, 1),
        "height": np.where(obstacle, 2.0, 0.0),
    }
    if with_phi:
        layers["phi"] = phi
    return MultiMap(G, layers)


@pytest.fixture(params=registry.names())
def name(request):
    return request.param


def test_registry_has_the_four_planners():
    assert {"shortest", "cover-only", "phi-grid", "encomp"} <= set(registry.names())
    assert registry.list() == registry.names()


def test_contract_ok_path(name):
    pl = registry.get(name, CFG)
    assert pl.name == name
    m = _maps()
    r = pl.plan(m, START, GOAL)
    assert r.planner == name and r.status is PlanStatus.OK and r.ok
    assert r.path_m.ndim == 2 and r.path_m.shape[1] == 2 and len(r.path_m) >= 2
    assert np.allclose(r.path_m[0], START.xy) and np.allclose(r.path_m[-1], GOAL)
    assert len(r.scores) == len(r.candidates) >= 1 and 0 <= r.chosen < len(r.candidates)
    assert np.array_equal(r.candidates[r.chosen].points_m, r.path_m)
    assert np.all(np.isfinite(r.scores))
    for c in r.candidates:
        assert c.valid and np.isfinite(c.cost) and c.length_m > 0
    # collision-free on the inflated obstacles, checked independently and finer
    trav = m["traversable"]
    blocked = inflate_blocked(trav < 0.5, G.resolution_m, CFG.cost.robot_radius_m)
    rate = rate_field(m["phi"], blocked, CFG.cost)
    assert polyline_cost(r.path_m, G, rate, m["phi"]).collision_free
    assert "total" in r.timings_ms and r.timings_ms["total"] >= 0


def test_contract_statuses(name):
    pl = registry.get(name, CFG)
    m = _maps()
    assert pl.plan(m, START, (40.0, 15.0)).status is PlanStatus.GOAL_OUTSIDE_MAP
    assert pl.plan(m, Pose2(-3.0, 1.0), GOAL).status is PlanStatus.START_OUTSIDE_MAP
    r = pl.plan(m, START, GOAL, time_budget_s=0.0)
    assert r.status is PlanStatus.NO_CANDIDATES_IN_BUDGET and not r.ok
    assert r.path_m.shape == (0, 2) and r.chosen == -1 and r.candidates == ()
    # goal inside the wall: nearest free goal
    r = pl.plan(m, START, (15.0, 15.0))
    assert r.status is PlanStatus.OK_SNAPPED and np.allclose(r.path_m[-1], r.goal_used)
    # start inside the wall: escape to the nearest free cell
    r = pl.plan(m, Pose2(15.0, 15.0), GOAL)
    assert r.status is PlanStatus.OK_SNAPPED and np.allclose(r.path_m[0], (15.0, 15.0))
    # wall across the whole map: unreachable
    wall = np.zeros(G.shape, bool)
    wall[29:31, :] = True
    assert pl.plan(_maps(obstacle=wall), START, GOAL).status is PlanStatus.GOAL_UNREACHABLE


def test_contract_bad_input(name):
    pl = registry.get(name, CFG)
    m = _maps()
    with pytest.raises(InputError, match="goal_xy"):
        pl.plan(m, START, (np.nan, 3.0))
    with pytest.raises(InputError, match="maps"):
        pl.plan({"traversable": 1}, START, GOAL)
    with pytest.raises(InputError, match="traversable"):
        pl.plan(MultiMap(G, {"phi": np.zeros(G.shape)}), START, GOAL)
    with pytest.raises(InputError, match="time_budget_s"):
        pl.plan(m, START, GOAL, time_budget_s=-1.0)
    with pytest.raises(InputError, match="start"):
        pl.plan(m, "nowhere", GOAL)


def test_nan_phi_is_pessimistic_and_negative_phi_raises():
    m = _maps()
    phi = m["phi"].copy()
    phi[:, :] = np.nan
    for name in ("phi-grid", "encomp"):
        r = registry.get(name, CFG).plan(m.with_layers(phi=phi), START, GOAL)
        assert r.ok and r.candidates[r.chosen].phi_cost == pytest.approx(r.candidates[r.chosen].length_m, rel=0.05)
        with pytest.raises(InputError, match="phi"):
            registry.get(name, CFG).plan(m.with_layers(phi=-np.ones(G.shape)), START, GOAL)
    with pytest.raises(InputError, match="phi"):
        registry.get("phi-grid", CFG).plan(_maps(with_phi=False), START, GOAL)


def test_phi_planners_avoid_exposure_that_shortest_takes():
    m = _maps()
    res = {n: registry.get(n, CFG).plan(m, START, GOAL) for n in ("shortest", "phi-grid", "encomp")}
    exp = {n: r.candidates[r.chosen].phi_cost for n, r in res.items()}
    assert exp["phi-grid"] < exp["shortest"] and exp["encomp"] < exp["shortest"]
    assert res["shortest"].candidates[0].length_m <= res["phi-grid"].candidates[0].length_m


class _PreferLongest:
    def __init__(self):
        self.calls = 0

    def rank(self, state, candidates):
        assert isinstance(state, RankState) and state.maps.grid is G
        self.calls += 1
        return np.array([c.length_m for c in candidates])


def test_encomp_uses_the_ranker():
    rk = _PreferLongest()
    assert isinstance(rk, registry.Ranker)
    r = registry.get("encomp", CFG).plan(_maps(), START, GOAL, ranker=rk)
    assert rk.calls == 1 and r.ok and len(r.candidates) >= 2
    assert r.chosen == int(np.argmax([c.length_m for c in r.candidates]))
    plain = registry.get("encomp", CFG).plan(_maps(), START, GOAL)
    assert plain.chosen == int(np.argmin([c.cost for c in plain.candidates]))

    class Bad:
        def rank(self, state, candidates):
            return np.zeros(1)

    with pytest.raises(InputError, match="ranker"):
        registry.get("encomp", CFG).plan(_maps(), START, GOAL, ranker=Bad())


def test_registry_errors():
    with pytest.raises(InputError, match="unknown planner 'nope'"):
        registry.get("nope")
    with pytest.raises(InputError, match="already registered"):
        registry.register("shortest", registry.ShortestPlanner)
    with pytest.raises(ConfigError):
        registry.get("shortest", config="fast")
    with pytest.raises(ConfigError, match="PlannerConfig.seed must be an int, got 1.5"):
        PlannerConfig(seed=1.5)


class _CriticLike:
    """Shape of learned.Critic: observe() -> state, rank(state, paths) -> Ranking(q_min, order)."""

    def observe(self, maps, pose, goal_xy):
        return ("state", pose.x_m)

    def rank(self, state, paths):
        from types import SimpleNamespace

        assert state[0] == "state" and all(np.asarray(p).shape[1] == 2 for p in paths)
        q = -np.array([len(p) for p in paths], dtype=float)  # prefer fewest vertices
        return SimpleNamespace(q_min=q, order=np.argsort(-q))


def test_encomp_accepts_a_critic_shaped_ranker():
    r = registry.get("encomp", CFG).plan(_maps(), START, GOAL, ranker=_CriticLike())
    assert r.ok and r.chosen == int(np.argmin([len(c.points_m) for c in r.candidates]))
    assert np.array_equal(r.candidates[0].xy, r.candidates[0].points_m)
