"""LiDAR geometry, line-of-sight truth, collisions and determinism on hand-made worlds."""
import math

import numpy as np
import pytest

from encomp.errors import InputError
from encomp.geometry import Pose2
from encomp.grid import GridSpec
from encomp.sim import LidarConfig, ObjectSpec, Scenario, SimConfig, Simulator, Terrain, ThreatSpec, World


def world(objects=(), threats=None, terrain=Terrain("flat")):
    threats = threats or (ThreatSpec(waypoints=((5.0, 50.0),)),)
    return Scenario(name="t", seed=0, time_limit_s=60.0, bounds_m=(0.0, 0.0, 100.0, 100.0), terrain=terrain,
                    objects=tuple(objects), threats=tuple(threats), start=Pose2(50.0, 50.0, 0.0), goal_xy=(90.0, 90.0))


def test_box_at_known_distance_gives_right_ranges():
    # a 2 m tall box whose near face is 10 m ahead (x = 60) of a sensor at (50, 50, 0.6)
    s = world([ObjectSpec("box", (61.0, 50.0), size=(2.0, 6.0, 2.0))])
    sim = Simulator(s, seed=1, config=SimConfig(lidar=LidarConfig(dropout_prob=0.0, range_noise_m=0.02)))
    scan = sim.scan()
    ps = scan.points_sensor
    az = np.degrees(np.arctan2(ps[:, 1], ps[:, 0]))
    el = np.degrees(np.arctan2(ps[:, 2], np.hypot(ps[:, 0], ps[:, 1])))
    front = (np.abs(az) < 1.0) & (np.abs(el) < 0.2)  # the horizontal beam straight ahead
    assert front.sum() >= 5
    r = np.linalg.norm(ps[front], axis=1)
    assert np.median(r) == pytest.approx(10.0, abs=0.03) and r.std() < 0.05
    # and the points lie on the face x = 60 in the world frame
    assert np.abs(scan.points_world[front, 0] - 60.0).max() < 0.1
    # ground returns of a downward beam: z ≈ 0 in the world
    ground = scan.points_world[scan.ring == 0]
    assert np.abs(ground[:, 2]).max() < 0.1
    assert len(scan) <= sim.lidar.config.n_rays == 57600


def test_same_seed_same_scan_and_trajectory():
    s = world([ObjectSpec("tree", (60.0, 52.0), trunk_radius_m=0.3, trunk_height_m=5.0, canopy_radius_m=2.0, canopy_base_m=3.0)])
    runs = []
    for _ in range(2):
        sim = Simulator(s, seed=42)
        poses = [tuple(sim.step(1.0, 0.2).odom.pose.as_array()) for _ in range(15)]
        runs.append((poses, sim.scan().points_world, sim.step(0.5, 0.0).gps.xy_m))
    assert runs[0][0] == runs[1][0]
    assert np.array_equal(runs[0][1], runs[1][1])
    assert np.array_equal(runs[0][2], runs[1][2], equal_nan=True)
    other = Simulator(s, seed=43)
    assert [tuple(other.step(1.0, 0.2).odom.pose.as_array()) for _ in range(15)] != runs[0][0]


def sees(s, robot_xy):
    sim = Simulator(s)
    return bool(sim.sight_truth(Pose2(*robot_xy, 0.0))[0][0])


def test_open_field_is_visible_and_wall_hides():
    assert sees(world(), (30.0, 50.0))
    wall = ObjectSpec("wall", (20.0, 50.0), size=(0.3, 8.0, 2.5))
    assert not sees(world([wall]), (30.0, 50.0))
    # a wall lower than the robot's top (0.6 m) does not hide the sensor
    low = ObjectSpec("wall", (20.0, 50.0), size=(0.3, 8.0, 0.3))
    assert sees(world([low]), (30.0, 50.0))


def test_range_and_field_of_view():
    far = world(threats=(ThreatSpec(waypoints=((5.0, 50.0),), range_m=20.0),))
    assert not sees(far, (30.0, 50.0)) and sees(far, (20.0, 50.0))
    # facing away (west) with 90° FOV: the robot to the east is not seen
    away = world(threats=(ThreatSpec(waypoints=((5.0, 50.0),), fov_deg=90.0, heading_deg=180.0),))
    assert not sees(away, (30.0, 50.0))
    facing = world(threats=(ThreatSpec(waypoints=((5.0, 50.0),), fov_deg=90.0, heading_deg=0.0),))
    assert sees(facing, (30.0, 50.0))


def test_canopy_above_eye_level_does_not_hide_robot_in_the_open():
    tree = ObjectSpec("tree", (17.0, 50.0), trunk_radius_m=0.2, trunk_height_m=6.0, canopy_radius_m=3.0, canopy_base_m=3.0)
    assert sees(world([tree]), (30.0, 50.0 + 0.0 + 1.0))  # sight line passes under the canopy, beside the trunk
    # but the trunk itself hides a robot straight behind it at the same height
    trunk = ObjectSpec("tree", (17.0, 50.0), trunk_radius_m=1.0, trunk_height_m=6.0, canopy_radius_m=0.0, canopy_base_m=3.0)
    assert not sees(world([trunk]), (30.0, 50.0))


def test_hill_hides():
    hill = Terrain("hills", n_hills=0, hills=((20.0, 50.0, 3.0, 4.0),))
    assert not sees(world(terrain=hill), (35.0, 50.0))
    assert sees(world(), (35.0, 50.0))


def test_collision_stops_robot():
    s = world([ObjectSpec("box", (53.0, 50.0), size=(2.0, 4.0, 1.0))])
    sim = Simulator(s, seed=0)
    hit = None
    for _ in range(60):
        st = sim.step(1.0, 0.0)
        if st.collided:
            hit = st
            break
    assert hit is not None
    assert sim.world.clearance(hit.pose.xy[None])[0] >= sim.config.robot.radius_m - 1e-9
    assert sim.v == 0.0


def test_detection_after_detection_time():
    s = world(threats=(ThreatSpec(waypoints=((30.0, 50.0),), detection_time_s=1.0),))
    sim = Simulator(s, seed=0)
    steps = [sim.step(0.0, 0.0) for _ in range(12)]
    first = next(k for k, st in enumerate(steps) if st.detected)
    assert first == 9  # exposure reaches 1.0 s after the 10th step of 0.1 s


def test_limits_and_acceleration():
    sim = Simulator(world(), seed=0)
    st = sim.step(5.0, 9.0)
    assert st.v_mps == pytest.approx(0.1) and st.omega_radps == pytest.approx(0.3)  # a·dt, α·dt
    for _ in range(40):
        st = sim.step(5.0, 9.0)
    assert st.v_mps == pytest.approx(2.0) and st.omega_radps == pytest.approx(1.5)


def test_height_and_footprint_truth():
    s = world([ObjectSpec("box", (50.0, 50.0), size=(2.0, 2.0, 3.0))])
    w = World(s)
    g = GridSpec(45.0, 45.0, 0.5, (20, 20))
    h = w.height_truth(g)
    fp = w.footprint_mask(g)
    assert fp.sum() == 16 and np.allclose(h[fp], 3.0, atol=0.06)
    assert np.allclose(h[~fp], 0.0, atol=1e-6)


@pytest.mark.parametrize("name", ["urban", "forest"])
def test_sight_truth_many_is_sight_truth_pose_by_pose(name):
    from encomp.sim import load_scenario

    sim = Simulator(load_scenario(name))
    rng = np.random.default_rng(5)
    poses = np.column_stack([rng.uniform(0, 120, (300, 2)), rng.uniform(-math.pi, math.pi, 300)])
    times = [0.0, 17.3, 61.0]  # the patrol of each scenario moves between them
    many = sim.sight_truth_many(poses, times)
    assert many.shape == (3, 300, len(sim.scenario.threats)) and many.any()
    for k, t in enumerate(times):
        assert np.array_equal(sim.sight_truth_many(poses, t), many[k])
        for q, row in zip(poses[::10], many[k, ::10]):
            assert np.array_equal(sim.sight_truth(Pose2(*q), t)[0], row)
    some = [len(sim.scenario.threats) - 1, 0]
    assert np.array_equal(sim.sight_truth_many(poses, times, threats=some), many[:, :, some])
    with pytest.raises(InputError, match="threats must be indices"):
        sim.sight_truth_many(poses, 0.0, threats=[7])


def test_line_of_sight_pairs_match_the_product():
    s = world([ObjectSpec("box", (61.0, 50.0), size=(2.0, 6.0, 2.0))])
    w = World(s)
    eyes = np.array([[50.0, 50.0, 1.0], [50.0, 60.0, 1.0]])
    tg = np.array([[70.0, 50.0, 0.5], [70.0, 60.0, 0.5]])
    assert w.line_of_sight_pairs(eyes, tg).tolist() == np.diag(w.line_of_sight(eyes, tg)).tolist() == [False, True]
