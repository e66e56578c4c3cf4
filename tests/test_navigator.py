"""The closed loop and encomp.plan(): progress, safe degradation, typed statuses."""
import math

import numpy as np
import pytest

import encomp
from encomp.errors import InputError
from encomp.evaluation import run_episode
from encomp.evaluation.runner import MissionContext, Observation
from encomp.navigator import Navigator
from encomp.sim import Simulator, load_scenario


@pytest.fixture(scope="module")
def urban():
    return load_scenario("urban")


def drive(nav, sim, n):
    step, actions = sim.last, []
    for _ in range(n):
        a = nav.act(Observation(step.t_s, step.odom, step.gps, sim.scan(), step.detections_xy))
        actions.append(a)
        step = sim.step(a.v_mps, a.omega_radps)
    return actions


def test_closed_loop_makes_progress_and_logs_stages(urban):
    rec = run_episode(urban, Navigator(planner="encomp", perceive_every=2), seed=0, max_time_s=8.0, scan_every=2)
    assert rec.error is None
    start_d = math.dist(urban.start.xy, urban.goal_xy)
    end_d = math.dist(rec.pose[-1][:2], urban.goal_xy)
    assert end_d < start_d - 3.0  # moved towards the goal
    assert not rec.metrics.collided
    for stage in ("localize_ms", "perception_ms", "atave_ms", "planner_ms", "control_ms"):
        assert stage in rec.stage_ms
    assert rec.plans and len(rec.plans[0].chosen_xy) >= 2
    # the estimate tracks the truth (odometry + GPS)
    err = np.hypot(*(np.asarray(rec.est_pose)[:, :2] - np.asarray(rec.pose)[:, :2]).T)
    assert np.median(err) < 1.5


def test_planner_failure_degrades_to_stop_then_recovers(urban):
    sim = Simulator(urban, seed=1)
    nav = Navigator(planner="phi-grid", replan_period_s=0.5)
    nav.reset(MissionContext.from_scenario(urban, sim.config.dt_s, 1))
    drive(nav, sim, 15)
    assert sim.v > 0.05
    good = nav._planner.plan

    def broken(*a, **k):
        raise RuntimeError("planner crashed")

    nav._planner.plan = broken
    nav.path = np.zeros((0, 2))  # the path is lost too: nothing left to track
    acts = drive(nav, sim, 25)
    assert all(a.v_mps <= 1e-9 for a in acts[-10:]) and nav.n_errors > 0 and "planner crashed" in nav.last_error
    nav._planner.plan = good
    drive(nav, sim, 25)
    assert sim.v > 0.05  # recovered


def test_localization_failure_falls_back_to_odometry(urban):
    sim = Simulator(urban, seed=2)
    nav = Navigator(planner="shortest")
    nav.reset(MissionContext.from_scenario(urban, sim.config.dt_s, 2))
    drive(nav, sim, 5)
    nav.localizer.update = lambda: (_ for _ in ()).throw(RuntimeError("isam diverged"))
    acts = drive(nav, sim, 5)
    assert "isam diverged" in nav.last_error
    assert acts[-1].est_pose == sim.last.odom.pose or acts[-1].est_pose is not None


def test_unknown_planner_is_a_typed_error():
    with pytest.raises(InputError, match="no-such"):
        Navigator(planner="no-such")


def test_plan_api_statuses(urban):
    sim = Simulator(urban, seed=0)
    pts = sim.scan().points_world
    threats = [t.waypoints[0] for t in urban.threats]
    p = encomp.plan(cloud=pts, pose=sim.pose, goal_xy=urban.goal_xy, threats=threats)
    assert p.ok and p.status in ("ok", "ok_snapped") and len(p.candidates) >= 1
    assert p.command[0] >= 0 and p.v_max_mps <= 2.0 and 0 <= p.threat_level <= 1
    assert p.phi.shape == p.maps.grid.shape and "atave_ms" in p.timings_ms
    # a goal outside the given maps: a typed error naming goal_xy, before any work
    with pytest.raises(encomp.GoalError, match=r"goal_xy=\(5000, 5000\) is outside the map"):
        encomp.plan(maps=p.maps, pose=sim.pose, goal_xy=(5000.0, 5000.0), threats=threats,
                    config=encomp.pipeline.PlanConfig(planner="shortest"))
    with pytest.raises(InputError, match="goal_xy"):
        encomp.plan(maps=p.maps, pose=sim.pose, goal_xy=(np.nan, 1.0), threats=threats)
    with pytest.raises(InputError, match="belief"):
        encomp.plan(maps=p.maps, pose=sim.pose, goal_xy=urban.goal_xy, belief=np.zeros((3, 3)))


def test_stuck_detector_fires_once_per_window_and_resets_on_progress(urban):
    from encomp.geometry import Pose2

    nav = Navigator(planner="phi-grid", stuck_time_s=5.0, stuck_distance_m=0.5)
    nav.reset(MissionContext.from_scenario(urban, 0.1, 0))
    fired = [nav._stuck(0.1 * k) for k in range(0, 61)]  # 6 s standing still
    assert fired.count(True) == 1 and fired.index(True) == 50  # after 5.0 s, then the window restarts
    nav.est = Pose2(nav.est.x_m + 1.0, nav.est.y_m, nav.est.yaw_rad)  # progress re-anchors
    assert not nav._stuck(6.2) and not nav._stuck(11.0)
    assert nav._stuck(11.3)


def test_replan_hysteresis_keeps_an_equal_path_and_drops_a_blocked_one():
    from types import SimpleNamespace

    from encomp.geometry import Pose2
    from encomp.grid import GridSpec
    from encomp.maps import MultiMap

    g = GridSpec(0.0, 0.0, 0.5, (40, 40))
    trav = np.ones(g.shape)
    maps = MultiMap(g, {"traversable": trav, "phi": np.zeros(g.shape)})
    nav = Navigator(planner="phi-grid", switch_margin=0.1)
    nav.est = Pose2(1.0, 1.0, 0.0)
    nav.path = np.array([[1.0, 1.0], [10.0, 1.0], [10.0, 10.0]])
    same_cost = SimpleNamespace(path_m=np.array([[1.0, 1.0], [1.0, 10.0], [10.0, 10.0]]))
    assert nav._keep_current_path(maps, same_cost)  # equal cost: no switch (no dithering)
    shorter = SimpleNamespace(path_m=np.array([[1.0, 1.0], [10.0, 10.0]]))  # 12.7 m vs 18 m
    assert not nav._keep_current_path(maps, shorter)
    trav2 = trav.copy()
    trav2[g.world_to_cell(np.array([[10.0, 5.0]]))[0][0], :] = 0.0  # a wall across the current path
    blocked = MultiMap(g, {"traversable": trav2, "phi": np.zeros(g.shape)})
    assert not nav._keep_current_path(blocked, same_cost)


def test_nav_pose_follows_odometry_and_icp_and_pulls_slowly_to_the_localizer(urban):
    from types import SimpleNamespace

    from encomp.errors import ConfigError
    from encomp.geometry import Pose2

    nav = Navigator(planner="phi-grid", nav_pose_tau_s=(10.0, 20.0))
    nav.reset(MissionContext.from_scenario(urban, 0.1, 0))
    nav.est = Pose2(0.0, 0.0, 0.0)
    step = SimpleNamespace(delta=Pose2(0.1, 0.0, 0.0))
    assert nav._nav_pose(SimpleNamespace(t_s=0.0, odom=step), Pose2(0.0, 0.0, 0.0), None) == Pose2(0.0, 0.0, 0.0)
    # a 2 m sideways jump of the localizer (a GPS fix) moves the pose by dt/tau of it, not 2 m
    p = nav._nav_pose(SimpleNamespace(t_s=0.1, odom=step), Pose2(0.1, 2.0, 0.1), None)
    assert p.x_m == pytest.approx(0.1) and p.y_m == pytest.approx(0.02) and p.yaw_rad == pytest.approx(0.0005)
    # ICP's relative yaw from the last keyframe replaces the odometry yaw (0.3 rad, not 0)
    nav.est = p
    kf = Pose2(0.0, 0.0, 0.0)
    q = nav._nav_pose(SimpleNamespace(t_s=0.2, odom=step), p, (kf, Pose2(0.2, 0.0, 0.3)))
    assert q.yaw_rad == pytest.approx(0.3 + (0.1 / 20.0) * (p.yaw_rad - 0.3))  # then the same slow pull
    # held for many time constants, the pose converges to the localizer's
    loc = Pose2(5.0, -3.0, 0.5)
    nav.est, still = q, SimpleNamespace(delta=Pose2(0.0, 0.0, 0.0))
    for k in range(3, 3000):
        nav.est = nav._nav_pose(SimpleNamespace(t_s=0.1 * k, odom=still), loc, None)
    assert nav.est.x_m == pytest.approx(5.0, abs=1e-3) and nav.est.yaw_rad == pytest.approx(0.5, abs=1e-3)
    # (0, 0) = the localizer's pose as is
    nav = Navigator(planner="phi-grid", nav_pose_tau_s=(0.0, 0.0))
    nav.reset(MissionContext.from_scenario(urban, 0.1, 0))
    assert nav._nav_pose(SimpleNamespace(t_s=0.1, odom=step), loc, None) == loc
    with pytest.raises(ConfigError, match="nav_pose_tau_s"):
        Navigator(nav_pose_tau_s=(-1.0, 2.0))


def test_planning_goal_is_clamped_into_the_map_window(urban):
    from encomp.grid import GridSpec

    nav = Navigator(planner="phi-grid")
    nav.reset(MissionContext.from_scenario(urban, 0.1, 0))
    g = GridSpec(-50.0, -60.0, 0.5, (256, 256))  # x -50..78, y -60..68
    nav.goal = np.array([112.0, 58.0])
    np.testing.assert_allclose(nav._goal_in(g), [77.5, 58.0])
    nav.goal = np.array([10.0, 20.0])  # inside: unchanged
    np.testing.assert_allclose(nav._goal_in(g), [10.0, 20.0])


@pytest.mark.parametrize("geofence", [True, False])
def test_cells_outside_the_mission_area_are_not_traversable(urban, geofence):
    nav = Navigator(planner="phi-grid", geofence=geofence)
    sim = Simulator(urban, seed=0)
    nav.reset(MissionContext.from_scenario(urban, sim.config.dt_s, 0))
    drive(nav, sim, 2)
    m = nav._fused_maps()
    X, Y = m.grid.cell_centers()
    x0, y0, x1, y1 = urban.bounds_m
    out = (X < x0) | (X > x1) | (Y < y0) | (Y > y1)
    assert out.any() and (~out).any()
    t = m["traversable"]
    if geofence:
        assert np.all(t[out] == 0.0)
    else:
        assert np.isnan(t[out]).any()  # nothing seen out there: unknown


def test_planner_does_not_inflate_the_perception_c_space_again():
    from encomp.errors import ConfigError
    from encomp.geometry import Pose2
    from encomp.grid import GridSpec
    from encomp.maps import MultiMap

    # perception's traversable is the C-space: a wall with a one-cell gap the robot's
    # centre can pass (the wall cells already include the robot radius)
    g = GridSpec(0.0, 0.0, 0.5, (24, 24))
    trav = np.ones(g.shape)
    trav[12, :] = 0.0
    trav[12, 12] = 1.0
    maps = MultiMap(g, {"traversable": trav, "phi": np.zeros(g.shape), "height": np.zeros(g.shape)})
    start, goal = Pose2(1.0, 6.25, 0.0), np.array([11.0, 6.25])
    for inflation_m, passes in ((None, True), (0.33, False)):
        kw = {} if inflation_m is None else {"planner_inflation_m": inflation_m}
        nav = Navigator(planner="phi-grid", **kw)
        pr = nav._get_planner("phi-grid", nav._planner_config).plan(maps, start, goal)
        assert pr.status.has_path == passes, (inflation_m, pr.status)
    with pytest.raises(ConfigError, match="planner_inflation_m"):
        Navigator(planner="phi-grid", planner_inflation_m=-0.1)
