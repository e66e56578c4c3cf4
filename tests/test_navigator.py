"""The closed loop and encomp.plan(): progress, safe degradation, typed statuses."""
import math

import numpy as np
import pytest

import encomp
from encomp.errors import InputError
from encomp.evaluation import run_episode
from encomp.types import MissionContext, Observation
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
    rec = run_episode(urban, Navigator(planner="encomp"), seed=0, max_time_s=8.0, scan_every=2)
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


class SwitchableCritic:
    """A ranker for ``encomp`` that raises while ``broken`` (a crashing stage)."""

    broken = False

    def rank(self, state, candidates):
        if self.broken:
            raise RuntimeError("planner crashed")
        return -np.array([c.cost for c in candidates])


def test_planner_failure_degrades_then_recovers(urban):
    sim = Simulator(urban, seed=1)
    critic = SwitchableCritic()
    nav = Navigator(planner="encomp", critic=critic, replan_period_s=0.5)
    nav.reset(MissionContext.from_scenario(urban, sim.config.dt_s, 1))
    drive(nav, sim, 15)
    assert sim.v > 0.05
    critic.broken = True
    acts = drive(nav, sim, 60)  # the tracked path goes stale (3 s), then the robot slows and stops
    assert nav.n_errors > 0 and "planner crashed" in nav.last_error
    assert acts[-1].v_mps <= nav.config.watchdog.degraded_speed_mps + 1e-9
    critic.broken = False
    drive(nav, sim, 25)
    assert sim.v > 0.05  # recovered


def test_localization_failure_falls_back_to_odometry(urban):
    sim = Simulator(urban, seed=2)
    nav = Navigator(planner="shortest")
    nav.reset(MissionContext.from_scenario(urban, sim.config.dt_s, 2))
    drive(nav, sim, 5)
    nav.localizer.update = lambda: (_ for _ in ()).throw(RuntimeError("isam diverged"))
    step = sim.last
    act = nav.act(Observation(step.t_s, step.odom, step.gps, sim.scan(), step.detections_xy))
    assert "isam diverged" in nav.last_error
    assert act.est_pose == step.odom.pose  # dead reckoning on the odometry pose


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
                    config=encomp.navigator.NavigatorConfig().with_overrides(planner="shortest"))
    with pytest.raises(InputError, match="goal_xy"):
        encomp.plan(maps=p.maps, pose=sim.pose, goal_xy=(np.nan, 1.0), threats=threats)
    with pytest.raises(InputError, match="belief"):
        encomp.plan(maps=p.maps, pose=sim.pose, goal_xy=urban.goal_xy, belief=np.zeros((3, 3)))


def test_planning_goal_is_clamped_into_the_map_window():
    from encomp.grid import GridSpec
    from encomp.navigation import goal_in_window

    g = GridSpec(-50.0, -60.0, 0.5, (256, 256))  # x -50..78, y -60..68
    np.testing.assert_allclose(goal_in_window((112.0, 58.0), g), [77.5, 58.0])
    np.testing.assert_allclose(goal_in_window((10.0, 20.0), g), [10.0, 20.0])  # inside: unchanged


def test_planner_does_not_inflate_the_perception_c_space_again():
    from encomp.geometry import Pose2
    from encomp.grid import GridSpec
    from encomp.maps import MultiMap
    from planners.registry import get

    # perception's traversable is the C-space: a wall with a one-cell gap the robot's
    # centre can pass (the wall cells already include the robot radius)
    g = GridSpec(0.0, 0.0, 0.5, (24, 24))
    trav = np.ones(g.shape)
    trav[12, :] = 0.0
    trav[12, 12] = 1.0
    maps = MultiMap(g, {"traversable": trav, "phi": np.zeros(g.shape), "height": np.zeros(g.shape)})
    start, goal = Pose2(1.0, 6.25, 0.0), np.array([11.0, 6.25])
    navigator_pc = encomp.navigator.NavigatorConfig().planner_config()
    assert get("phi-grid", navigator_pc).plan(maps, start, goal).status.has_path
    # the planners' own default (0.33 m) would grow the wall again and close the gap
    assert not get("phi-grid").plan(maps, start, goal).status.has_path


def test_overrides_reach_the_parts_and_unknown_names_fail():
    from encomp.errors import ConfigError

    nav = Navigator(planner="phi-grid", perceive_every=1, replan_period_s=0.5, scan_match_period_s=0.0)
    c = nav.config
    assert (c.planner, c.maps.perceive_every, c.replan.replan_period_s, c.pose.scan_match_period_s) == \
        ("phi-grid", 1, 0.5, 0.0)
    with pytest.raises(ConfigError, match="perceive_evry"):
        Navigator(perceive_evry=1)


def test_the_episode_seed_draws_the_roadmap(urban):
    """Same seed, same decision; another seed, another roadmap (the encomp planner samples one)."""
    def first_candidates(seed):
        sim = Simulator(urban, seed=0)  # the same sensor readings for every planner seed
        nav = Navigator(planner="encomp", use_critic=False)
        nav.reset(MissionContext.from_scenario(urban, sim.config.dt_s, seed))
        st = sim.last
        act = nav.act(Observation(st.t_s, st.odom, st.gps, sim.scan(), st.detections_xy))
        assert act.plan is not None
        return [np.asarray(c) for c in act.plan.candidates_xy]

    a, b, c = first_candidates(1), first_candidates(1), first_candidates(2)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    assert len(a) != len(c) or not all(x.shape == y.shape and np.array_equal(x, y) for x, y in zip(a, c))
    nav = Navigator(planner="phi-grid")
    with pytest.raises(InputError, match="seed"):
        nav.reset(MissionContext.from_scenario(urban, 0.1, -1))
