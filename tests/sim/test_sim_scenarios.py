"""Scenario files: schema errors and the shipped scenarios' promises."""
import math

import numpy as np
import pytest

from encomp.errors import ScenarioError
from encomp.sim import Simulator, generate, load_scenario, route_exposure

BASE = """
seed = 1
time_limit_s = 60.0
[world]
bounds_m = [0.0, 0.0, 50.0, 50.0]
[robot]
start = [5.0, 5.0, 0.0]
goal = [45.0, 45.0]
[[objects]]
kind = "building"
center = [25.0, 25.0]
size = [4.0, 4.0, 3.0]
[[threats]]
position = [40.0, 10.0]
"""


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("edit, field, value", [
    (("[[threats]]", "[[threats"), "<toml>", "malformed"),
    (("seed = 1\n", ""), None, None),  # seed is optional: no error
    (("[robot]\n", "[robot]\nbogus = 1\n"), "robot.bogus", "unknown key"),
    (("size = [4.0, 4.0, 3.0]", "size = [4.0, -4.0, 3.0]"), "objects[0].size", "-4.0"),
    (("position = [40.0, 10.0]", "position = [80.0, 10.0]"), "threats[0].position", "80.0"),
    (("start = [5.0, 5.0, 0.0]", "start = [25.0, 25.0, 0.0]"), "robot.start", "objects[0]"),
    (("goal = [45.0, 45.0]", "goal = [45.0, 55.0]"), "robot.goal", "55.0"),
    (("goal = [45.0, 45.0]", ""), "robot.goal", "missing"),
    (('kind = "building"', 'kind = "castle"'), "objects[0].kind", "castle"),
    (("time_limit_s = 60.0", "time_limit_s = -1.0"), "time_limit_s", "-1.0"),
    (("[[threats]]\nposition = [40.0, 10.0]", ""), "threats", "non-empty"),
])
def test_scenario_errors_name_file_field_value(tmp_path, edit, field, value):
    p = write(tmp_path, BASE.replace(*edit))
    if field is None:
        assert load_scenario(p).seed == 0
        return
    with pytest.raises(ScenarioError) as ei:
        load_scenario(p)
    msg = str(ei.value)
    assert str(p) in msg and field in msg and value in msg


def test_unknown_scenario_name():
    with pytest.raises(ScenarioError, match="known names"):
        load_scenario("atlantis")


@pytest.mark.parametrize("name", ["urban", "forest", "mixed"])
def test_shipped_scenarios_meet_the_brief(name):
    """≥100 m × 100 m, start-goal ≥ 40 m, ≥2 threats; the direct route is mostly exposed and
    the reference covert route mostly hidden (ground-truth ray casting at 1 m/s)."""
    s = load_scenario(name)
    assert min(s.size_m) >= 100
    assert math.dist(s.start.xy, s.goal_xy) >= 40
    assert len(s.threats) >= 2
    sim = Simulator(s)
    direct = route_exposure(sim, np.vstack([s.start.xy, s.goal_xy]), speed_mps=1.0).mean()
    covert = route_exposure(sim, np.vstack([s.start.xy, s.covert_route, s.goal_xy]), speed_mps=1.0).mean()
    # measured 2026-12-13 (direct / covert): urban 0.80 / 0.00, forest 0.79 / 0.00, mixed 0.79 / 0.00;
    # covert route lengths 116 m vs 104 m direct (1.12x)
    assert direct >= 0.65, f"{name}: direct route exposure {direct:.2f}"
    assert covert <= 0.30, f"{name}: covert route exposure {covert:.2f}"
    # the covert route is drivable: it never enters an object
    r = np.vstack([s.start.xy, s.covert_route, s.goal_xy])
    q = np.concatenate([np.linspace(r[k], r[k + 1], 50) for k in range(len(r) - 1)])
    assert (sim.world.clearance(q) > sim.config.robot.radius_m).all()


@pytest.mark.parametrize("kind", ["urban", "forest", "mixed"])
def test_generate_is_deterministic_and_valid(kind):
    a, b, c = generate(kind, 3), generate(kind, 3), generate(kind, 4)
    assert a == b and a != c
    sim = Simulator(a)
    assert not sim.world.collides(a.start.xy, sim.config.robot.radius_m)
    assert not sim.world.collides(np.asarray(a.goal_xy), sim.config.robot.radius_m)
    assert math.dist(a.start.xy, a.goal_xy) >= 40 and len(a.threats) >= 2


def follow(sim, waypoints, speed=1.0):
    """Drive the true robot along waypoints (pure pursuit on the true pose, test only)."""
    from encomp.geometry import wrap_angle

    wps = [np.asarray(w, float) for w in waypoints]
    k, step = 0, sim.last
    while not step.done:
        while k < len(wps) - 1 and np.hypot(*(wps[k] - sim.pose.xy)) < 1.0:
            k += 1
        d = wps[k] - sim.pose.xy
        err = wrap_angle(math.atan2(d[1], d[0]) - sim.pose.yaw_rad)
        step = sim.step(speed * max(0.0, math.cos(err)), 2.0 * err)
    return step


@pytest.mark.parametrize("name", ["urban", "forest", "mixed"])
def test_covert_route_can_be_driven_undetected_and_direct_cannot(name):
    s = load_scenario(name)
    covert = follow(Simulator(s, seed=0), list(s.covert_route) + [s.goal_xy])
    assert covert.goal_reached and not covert.collided and not covert.detected
    direct = follow(Simulator(s, seed=0), [s.goal_xy])
    assert direct.detected
