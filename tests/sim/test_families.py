"""Scenario families: deterministic worlds that load back exactly, free start and goal, and a
stored hidden route that the simulator's truth confirms (per pose, through route_exposure)."""
import dataclasses
import functools
import math

import numpy as np
import pytest

from encomp.errors import ConfigError, InputError, ScenarioError
from encomp.sim import (Simulator, load_scenario, parse_scenario_text, route_exposure, save_scenario,
                        scenario_to_toml)
from encomp.sim.families import (FAMILY_CONFIGS, FAMILY_NAMES, REGRESSION_WORLDS, SPLITS, TerrainConfig,
                                 check_route, family_world, generate_family, split_seeds, suite_worlds,
                                 timed_leg_exposure, world_name)

#: two seeds per family whose first draws pass (fast); the worlds differ
SEEDS = {"street-grid-patrol": (1, 2), "multi-side": (3, 2), "elevated": (7, 2), "terrain": (2, 3),
         "forest-patrol": (5, 7), "open-timing": (0, 1), "goal-near-observer": (2, 1)}
GENERATED = [f for f in FAMILY_NAMES if f != "regression"]


@functools.lru_cache(maxsize=None)
def world(family, seed):
    return family_world(family, seed)


def polyline(s):
    return np.vstack([s.start.xy, s.covert_route, s.goal_xy])


def test_every_generated_family_has_a_config_and_test_seeds():
    assert set(GENERATED) == set(FAMILY_CONFIGS) == set(SEEDS)


@pytest.mark.parametrize("family", GENERATED)
def test_same_seed_same_text_other_seed_other_world(family):
    a, b = SEEDS[family]
    text = scenario_to_toml(world(family, a).scenario)
    assert scenario_to_toml(generate_family(family, a)) == text  # drawn again from scratch
    other = world(family, b).scenario
    assert scenario_to_toml(other) != text
    assert world(family, a).scenario.name == world_name(family, a) == f"{family}-{a}"


@pytest.mark.parametrize("family", GENERATED)
def test_round_trip_is_exact(family, tmp_path):
    s = world(family, SEEDS[family][0]).scenario
    back = parse_scenario_text(scenario_to_toml(s), source=s.source)
    assert back == s and repr(back) == repr(s)
    path = save_scenario(s, tmp_path / f"{s.name}.toml")
    assert load_scenario(path) == dataclasses.replace(s, source=str(path))


@pytest.mark.parametrize("family", GENERATED)
def test_start_goal_free_route_collision_free(family):
    fw = world(family, SEEDS[family][0])
    s = fw.scenario
    sim = Simulator(s)
    assert sim.world.clearance(np.array([s.start.xy, s.goal_xy])).min() >= 1.5
    assert len(s.covert_route) >= 1
    r = polyline(s)
    q = np.concatenate([np.linspace(r[k], r[k + 1], max(int(np.hypot(*(r[k + 1] - r[k])) / 0.05), 2))
                        for k in range(len(r) - 1)])
    assert (sim.world.clearance(q) > sim.config.robot.radius_m + 0.1).all()
    assert all(s.in_bounds(p) for p in q)
    chk = check_route(s, sim)
    assert chk.collision_free and chk.length_m / 1.0 <= 0.6 * s.time_limit_s
    # a real problem: the shortest collision-free route is seen
    assert fw.shortest_exposure >= FAMILY_CONFIGS[family].min_shortest_exposure


@pytest.mark.parametrize("family", [f for f in GENERATED if f != "open-timing"])
def test_route_is_hidden_from_every_threat(family):
    fw = world(family, SEEDS[family][0])
    s = fw.scenario
    sim = Simulator(s)
    r = polyline(s)
    chk = check_route(s, sim)
    assert chk.hidden and fw.timed_legs is None
    if all(t.is_static for t in s.threats):
        assert len(chk.times_s) == 1
        assert not route_exposure(sim, r).any()  # pose by pose, Simulator.sight_truth
        return
    # patrols: at all times, so at any speed and start time (route_exposure at 1 m/s from a few)
    assert chk.times_s[-1] > 30.0
    for t0 in (0.0, 13.7, 0.5 * chk.times_s[-1]):
        assert not route_exposure(sim, r, t_s=t0, speed_mps=1.0).any()


def test_open_timing_needs_timing_and_its_windows_hide_the_route():
    fw = world("open-timing", SEEDS["open-timing"][0])
    s = fw.scenario
    sim = Simulator(s)
    r = polyline(s)
    assert not check_route(s, sim).hidden  # no route is hidden at all times, not this one either
    assert fw.timed_legs[0][0] == 0 and fw.timed_legs[-1][1] == len(r) - 1 and fw.period_s > 0
    assert "wait at" in s.description
    for (i, j), windows in zip(fw.timed_legs, fw.windows_s):
        leg = r[i:j + 1]
        w0, w1 = max(windows, key=lambda w: w[1] - w[0])
        assert w1 - w0 >= FAMILY_CONFIGS["open-timing"].min_window_s
        t0 = 0.5 * round((w0 + w1) / 2 / 0.5)
        assert not route_exposure(sim, leg, t_s=t0, speed_mps=1.0).any()
        dep = np.arange(0.0, fw.period_s, 0.5)
        seen = timed_leg_exposure(s, leg, dep, sim)
        assert not seen[int(t0 / 0.5)]
    # the crossing is seen when the robot leaves at the wrong time
    i, j = fw.timed_legs[1]
    assert timed_leg_exposure(s, r[i:j + 1], np.arange(0.0, fw.period_s, 0.5), sim).any()
    # and waiting there is safe: the wait point at any time and heading
    wait = np.array([[*r[i], h] for h in np.linspace(-math.pi, math.pi, 8, endpoint=False)])
    assert not sim.sight_truth_many(wait, np.arange(0.0, fw.period_s, 0.5)).any()


def test_each_family_has_its_shape():
    sg = world("street-grid-patrol", 1).scenario
    assert sum(o.kind == "wall" for o in sg.objects) >= 3  # barricades for 2 watchers and the patrol
    assert sum(not t.is_static for t in sg.threats) == 1 and len(sg.threats) == 3
    el = world("elevated", 7).scenario
    assert any(8.0 <= t.eye_height_m <= 15.0 for t in el.threats)
    te = world("terrain", 2).scenario
    assert te.terrain.kind == "hills" and len(te.terrain.hills) >= 8 and len(te.objects) <= 30
    fp = world("forest-patrol", 5).scenario
    assert sum(not t.is_static for t in fp.threats) >= 2 and sum(o.kind == "tree" for o in fp.objects) >= 100
    gn = world("goal-near-observer", 2).scenario
    assert min(math.dist(t.waypoints[0], gn.goal_xy) for t in gn.threats) <= 12.0
    ms = world("multi-side", 3).scenario
    sides = {math.copysign(1, np.cross(np.subtract(ms.goal_xy, ms.start.xy), np.subtract(t.waypoints[0], ms.start.xy)))
             for t in ms.threats}
    assert len(ms.threats) >= 3 and sides == {-1.0, 1.0}  # observers on both flanks of the straight line
    ot = world("open-timing", 0).scenario
    assert [t.is_static for t in ot.threats] == [False]


@pytest.mark.parametrize("k", range(3))
def test_regression_family_is_the_bundled_scenarios(k):
    assert generate_family("regression", k) == load_scenario(REGRESSION_WORLDS[k])
    assert world_name("regression", k) == REGRESSION_WORLDS[k]


def test_splits_are_disjoint_and_give_the_suites():
    dev, rep = set(SPLITS["dev"]), set(SPLITS["report"])
    assert not dev & rep and len(dev) == len(rep) == 100
    assert split_seeds("report", 2) == [1000, 1001] and split_seeds("dev", 3) == [0, 1, 2]
    w = suite_worlds("report", ["terrain", "regression"], 4)
    assert w == [("terrain", 1000), ("terrain", 1001), ("terrain", 1002), ("terrain", 1003),
                 ("regression", 0), ("regression", 1), ("regression", 2)]
    assert all(s in dev for _, s in suite_worlds("dev", ["multi-side"], 100))


def test_errors_name_the_argument_and_value():
    with pytest.raises(InputError, match="bogus.*known: street-grid-patrol"):
        generate_family("bogus", 1)
    with pytest.raises(InputError, match="--families: unknown family 'nope'"):
        suite_worlds("dev", ["terrain", "nope"], 1, arg="--families")
    with pytest.raises(InputError, match="seed must be an int >= 0, got -1"):
        generate_family("terrain", -1)
    with pytest.raises(InputError, match="regression family has worlds 0..2"):
        generate_family("regression", 3)
    with pytest.raises(InputError, match="unknown split 'test'"):
        split_seeds("test", 1)
    with pytest.raises(InputError, match="TerrainConfig"):
        generate_family("elevated", 1, config=TerrainConfig())
    with pytest.raises(ConfigError, match="TerrainConfig.ridge_height_m"):
        TerrainConfig(ridge_height_m=(6.0, 4.0))
    with pytest.raises(ConfigError, match="TerrainConfig.valley_prob"):
        TerrainConfig(valley_prob=1.5)
    with pytest.raises(ScenarioError, match="terrain-2.*no world with a verified hidden route in 1 draws"):
        generate_family("terrain", 2, config=TerrainConfig(max_draws=1, min_shortest_exposure=1.01))


def test_a_changed_config_changes_the_world_and_keeps_the_guarantees():
    cfg = dataclasses.replace(FAMILY_CONFIGS["terrain"], ridge_height_m=(6.0, 6.0), valley_prob=0.0)
    s = generate_family("terrain", 2, config=cfg)
    assert s != world("terrain", 2).scenario
    assert check_route(s).hidden and check_route(s).collision_free
