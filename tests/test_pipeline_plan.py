"""encomp.plan: one decision from ready maps; typed Plan; statuses; bad input."""
from __future__ import annotations

import doctest

import numpy as np
import pytest

import encomp
from encomp.errors import ConfigError, InputError
from encomp.grid import GridSpec
from encomp.maps import MultiMap
from encomp.navigator import NavigatorConfig
from encomp.pipeline import Plan
from planners import registry

G = GridSpec(0.0, 0.0, 0.5, (80, 80))
X, Y = G.cell_centers()
CFG = NavigatorConfig(use_critic=False)


def _maps(phi=None):
    trav = np.ones(G.shape)
    trav[30:34, 10:40] = 0.0  # a wall x 15..17, y 5..20
    return MultiMap(G, {"traversable": trav, "phi": (Y > 15.0).astype(float) if phi is None else phi,
                        "height": np.where(trav == 0, 2.0, 0.0)})


def test_docstring_example_runs():
    import encomp.pipeline as mod

    r = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert r.attempted > 0 and r.failed == 0


def test_plan_returns_a_typed_plan():
    p = encomp.plan(_maps(), encomp.Pose2(2.0, 10.0, 0.0), (38.0, 10.0), config=CFG)
    assert isinstance(p, Plan) and p.status == "ok" and p.ok and p.planner == "encomp"
    assert np.allclose(p.path_m[0], (2.0, 10.0)) and np.allclose(p.path_m[-1], (38.0, 10.0))
    assert len(p.candidates) == len(p.scores) >= 2 and 0 <= p.chosen < len(p.candidates)
    assert p.ranked_by == "phi-cost" and p.atave is None  # the maps brought φ
    assert 0 < p.v_max_mps <= 2.0 and 0 < p.omega_max_radps <= 1.5
    assert 0 <= p.command[0] <= p.v_max_mps + 1e-9 and abs(p.command[1]) <= p.omega_max_radps + 1e-9
    assert p.phi.shape == G.shape
    for k in ("atave_ms", "planner_ms", "control_ms"):
        assert p.timings_ms[k] >= 0


def test_limits_drop_under_threat():
    calm = encomp.plan(_maps(np.zeros(G.shape)), encomp.Pose2(2.0, 10.0), (38.0, 10.0), config=CFG)
    hot = encomp.plan(_maps(np.ones(G.shape)), encomp.Pose2(2.0, 10.0), (38.0, 10.0), config=CFG)
    assert hot.threat_level > calm.threat_level
    assert hot.v_max_mps < calm.v_max_mps


def test_warm_planner_instance_and_other_planners():
    pl = registry.get("encomp", CFG.planner_config())
    a = encomp.plan(_maps(), encomp.Pose2(2.0, 10.0), (38.0, 10.0), planner=pl, config=CFG)
    b = encomp.plan(_maps(), encomp.Pose2(3.0, 10.0), (38.0, 12.0), planner=pl, config=CFG)
    assert a.ok and b.ok
    assert pl.generator.roadmap is not None
    for name in ("shortest", "phi-grid"):
        assert encomp.plan(_maps(), encomp.Pose2(2.0, 10.0), (38.0, 10.0), planner=name, config=CFG).ok


def test_statuses_not_exceptions():
    m = _maps()
    p = encomp.plan(m, encomp.Pose2(2.0, 10.0), (38.0, 10.0), config=CFG, time_budget_s=0.0)
    assert p.status == "no_candidates_in_budget"
    p = encomp.plan(m, encomp.Pose2(2.0, 10.0), (16.0, 10.0), config=CFG)  # goal inside the wall
    assert p.status == "ok_snapped"


def test_bad_input():
    with pytest.raises(InputError, match="pose"):
        encomp.plan(_maps(), "here", (38.0, 10.0))
    with pytest.raises(InputError, match="maps"):
        encomp.plan(None, encomp.Pose2(2.0, 10.0), (38.0, 10.0))
    with pytest.raises(ConfigError, match="map_resolution_m"):
        NavigatorConfig().with_overrides(map_resolution_m=-2.0)
    with pytest.raises(ConfigError):
        encomp.plan(_maps(), encomp.Pose2(2.0, 10.0), (38.0, 10.0), config="fast")


def test_plan_computes_phi_with_atave_from_a_belief():
    m = _maps()
    base = MultiMap(G, {k: v for k, v in m.layers.items() if k != "phi"})
    belief = np.zeros(G.shape)
    belief[40, 70] = 0.9  # a likely threat at (20.25, 35.25)
    p = encomp.plan(base, encomp.Pose2(2.0, 10.0), (38.0, 10.0), belief=belief, config=CFG)
    assert p.ok and "phi" in p.maps and p.phi.shape == G.shape and p.atave is not None
    assert np.nanmax(p.phi) > 0 and p.timings_ms["atave_ms"] > 0
    with pytest.raises(InputError, match="phi"):
        registry.get("phi-grid").plan(base, encomp.Pose2(2.0, 10.0), (38.0, 10.0))


def test_cover_attraction_penalises_distance_from_cover_only_beyond_near():
    import numpy as np
    import pytest

    from encomp.errors import InputError
    from encomp.grid import GridSpec
    from encomp.maps import MultiMap
    from encomp.navigation import with_cover_attraction

    g = GridSpec(0.0, 0.0, 1.0, (9, 1))
    cover = np.full(g.shape, np.nan)
    cover[0, 0] = 1.0  # one cover cell at x = 0.5
    phi = np.zeros(g.shape)
    phi[8, 0] = np.nan  # unobserved stays unobserved
    m = with_cover_attraction(MultiMap(g, {"cover": cover, "phi": phi}), 0.3, near_m=2.0, far_m=4.0)
    out = m["phi"][:, 0]
    # centre distances 0,1,2 m: no penalty; 3 m: half; >= 4 m: full weight
    np.testing.assert_allclose(out[:3], 0.0)
    np.testing.assert_allclose(out[3], 0.15)
    np.testing.assert_allclose(out[4:8], 0.3)
    assert np.isnan(out[8])
    np.testing.assert_array_equal(m["phi_atave"], phi)
    with pytest.raises(InputError, match="near_m"):
        with_cover_attraction(MultiMap(g, {"cover": cover, "phi": phi}), 0.3, near_m=3.0, far_m=2.0)


def test_unknown_cells_take_atave_prediction_from_known_occluders():
    from encomp.atave import AtaveConfig
    from encomp.navigation import threat_layers, with_predicted_unknown

    g = GridSpec(0.0, 0.0, 1.0, (40, 20))
    h = np.zeros(g.shape)
    h[20, :] = 3.0  # a known 3 m wall across x = 20.5
    h[22:, :10] = np.nan  # never observed, half behind the wall (y < 10) ...
    h[5:15, 10:] = np.nan  # ... and half on the threat's side (x 5..15, y >= 10)
    h[22:, 10:] = 0.0
    belief = np.zeros(g.shape)
    belief[2, 5] = 1.0  # the threat at (2.5, 5.5), west of the wall
    cfg = AtaveConfig(max_range_m=100.0)
    maps, res = threat_layers(MultiMap(g, {"height": h}), belief, None, cfg)
    phi = maps["phi"]
    assert np.isnan(phi[25:, 2:8]).all() and np.isnan(phi[6:14, 12:18]).all()  # unknown stays NaN here
    out = with_predicted_unknown(maps, res.phi, floor=0.2)["phi"]
    np.testing.assert_allclose(out[25:, 2:8], 0.2)  # behind the known wall: hidden, plus the floor
    assert (out[6:14, 12:18] > 0.5).all()  # in the open on the threat's side: seen
    known = ~np.isnan(phi)
    np.testing.assert_array_equal(out[known], phi[known])  # observed cells unchanged
    with pytest.raises(InputError, match="floor"):
        with_predicted_unknown(maps, res.phi, floor=1.5)


def test_predicted_unknown_rejects_a_phi_of_another_shape():
    from encomp.navigation import with_predicted_unknown

    g = GridSpec(0.0, 0.0, 1.0, (4, 3))
    m = MultiMap(g, {"phi": np.full(g.shape, np.nan)})
    with pytest.raises(InputError, match="phi_atave"):
        with_predicted_unknown(m, np.zeros((3, 4)), floor=0.2)


def test_geofence_blocks_cells_outside_the_mission_area_only():
    from encomp.navigation import with_geofence

    g = GridSpec(-2.0, -2.0, 1.0, (6, 6))  # cell centres -1.5 .. 3.5
    trav = np.full(g.shape, np.nan)  # never observed
    trav[3, 3] = 0.0
    m = MultiMap(g, {"traversable": trav, "height": np.zeros(g.shape)})
    out = with_geofence(m, (0.0, 0.0, 3.0, 3.0))
    t = out["traversable"]
    assert np.all(t[:2, :] == 0.0) and np.all(t[:, :2] == 0.0) and np.all(t[5, :] == 0.0) and np.all(t[:, 5] == 0.0)
    inside = t[2:5, 2:5]
    assert inside[1, 1] == 0.0 and np.isnan(np.delete(inside.ravel(), 4)).all()  # inside unchanged
    np.testing.assert_array_equal(out["height"], m["height"])
    assert with_geofence(m, (-10.0, -10.0, 10.0, 10.0)) is m  # all inside: the same maps
    for bad in ((0.0, 0.0, 3.0), (0.0, 0.0, -1.0, 3.0), (0.0, np.nan, 3.0, 3.0)):
        with pytest.raises(InputError, match="bounds_m"):
            with_geofence(m, bad)


# ------------------------------------------------------------------ goals out of reach
def _cloud():
    from encomp.perception.synthetic import lattice_box, lattice_ground

    return np.concatenate([lattice_ground(-10, 10, -10, 10, 0.25), lattice_box(2, 3, 2, 3, 0, 1, 0.1)])


def _no_perception(monkeypatch):
    import encomp.navigation.maps as mod

    def fail(*a, **k):
        raise AssertionError("perception started before the input was checked")

    monkeypatch.setattr(mod, "FusedMap", fail)


def test_goal_beyond_max_distance_is_goal_error_naming_goal_xy_before_any_work(monkeypatch):
    _no_perception(monkeypatch)
    with pytest.raises(encomp.GoalError, match=r"goal_xy.*1e\+09.*max_goal_distance_m=500"):
        encomp.plan(cloud=_cloud(), pose=(0.0, 0.0, 0.0), goal_xy=(1e9, 0.0), threats=[(5.0, 5.0)], config=CFG)
    assert issubclass(encomp.GoalError, InputError) and issubclass(encomp.GoalError, ValueError)


def test_max_goal_distance_is_a_config_field(monkeypatch):
    _no_perception(monkeypatch)
    cfg = NavigatorConfig().with_overrides(use_critic=False, max_goal_distance_m=50.0)
    with pytest.raises(encomp.GoalError, match=r"goal_xy=\(60, 0\) is 60 m .*max_goal_distance_m=50 m"):
        encomp.plan(cloud=_cloud(), pose=(0.0, 0.0), goal_xy=(60.0, 0.0), threats=[(5.0, 5.0)], config=cfg)
    with pytest.raises(ConfigError, match="max_goal_distance_m"):
        NavigatorConfig().with_overrides(max_goal_distance_m=float("nan"))


def test_map_window_too_many_cells_is_typed_error_before_any_work(monkeypatch):
    _no_perception(monkeypatch)
    with pytest.raises(ConfigError, match=r"map_resolution_m=0\.0001.*cells"):
        encomp.plan(cloud=_cloud(), pose=(0.0, 0.0), goal_xy=(5.0, 0.0), threats=[(5.0, 5.0)],
                    config=NavigatorConfig().with_overrides(use_critic=False, map_resolution_m=1e-4))
    with pytest.raises(ConfigError, match=r"map_size_m=100000000\.0 .*cells per side"):
        encomp.plan(cloud=_cloud(), pose=(0.0, 0.0), goal_xy=(5.0, 0.0), threats=[(5.0, 5.0)],
                    config=NavigatorConfig().with_overrides(use_critic=False, map_size_m=1e8))


def test_goal_outside_given_maps_is_goal_error_naming_the_map_extent():
    with pytest.raises(encomp.GoalError, match=r"goal_xy=\(50, 10\) is outside the map: x \[0\.0, 40\.0\)"):
        encomp.plan(_maps(), encomp.Pose2(2.0, 10.0), (50.0, 10.0), config=CFG)


def test_cloud_garbage_is_typed_error_naming_cloud(monkeypatch):
    _no_perception(monkeypatch)
    for bad in ("abc", np.zeros((10, 2)), np.full((0, 3), 1.0), np.full((10, 3), np.nan)):
        with pytest.raises(InputError, match="cloud"):
            encomp.plan(cloud=bad, pose=(0.0, 0.0), goal_xy=(5.0, 0.0), threats=[(5.0, 5.0)], config=CFG)


def test_threats_planner_and_command_of_the_wrong_kind_are_typed_errors():
    with pytest.raises(InputError, match="threats"):
        encomp.plan(_maps(), encomp.Pose2(2.0, 10.0), (38.0, 10.0), threats=5, config=CFG)
    with pytest.raises(InputError, match="planner"):
        encomp.plan(_maps(), encomp.Pose2(2.0, 10.0), (38.0, 10.0), planner=5, config=CFG)
    for bad in ("x", (np.nan, 0.0), (1.0,)):
        with pytest.raises(InputError, match="current_command"):
            encomp.plan(_maps(), encomp.Pose2(2.0, 10.0), (38.0, 10.0), current_command=bad, config=CFG)


@pytest.mark.parametrize("planner", ["encomp", "phi-grid"])
def test_plan_is_the_navigators_first_decision(planner):
    """plan() on the Navigator's first scan (registered at its pose), its pose and its mission
    makes the Navigator's first decision: the same path and the same command."""
    from encomp.navigation import registered_cloud
    from encomp.sim import Simulator, load_scenario
    from encomp.types import MissionContext, Observation

    scn = load_scenario("urban")
    sim = Simulator(scn, seed=4)
    ctx = MissionContext.from_scenario(scn, sim.config.dt_s, 4)
    nav = encomp.Navigator(planner=planner)
    nav.reset(ctx)
    st = sim.last
    obs = Observation(st.t_s, st.odom, st.gps, sim.scan(), st.detections_xy)
    act = nav.act(obs)
    assert act.mode == "replan" and len(nav.path) >= 2
    p = encomp.plan(cloud=registered_cloud(obs.scan, act.est_pose), pose=act.est_pose, context=ctx,
                    detections_xy=obs.detections_xy, config=nav.config)
    np.testing.assert_array_equal(p.path_m, nav.path)
    assert p.command == (act.v_mps, act.omega_radps)
    for name in ("phi", "tau", "belief", "traversable", "cover"):
        np.testing.assert_array_equal(p.maps[name], nav.maps[name], err_msg=name)
    assert p.ranked_by == ("critic" if planner == "encomp" else "phi-cost")
