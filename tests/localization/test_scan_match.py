import numpy as np
import pytest

from encomp.errors import ConfigError, InputError
from encomp.geometry import Pose2
from encomp.localization import (Localizer, ScanMatchConfig, above_local_ground, icp_pose2, keyframe_points,
                                  match_keyframes)
from encomp.localization.scan_match import MAX_JUMP_YAW_RAD, MIN_POINTS


def _scene(rng):
    # walls and posts around the robot, body frame, z in [0, 2]
    wall = np.column_stack([np.linspace(-10, 10, 400), np.full(400, 6.0), rng.uniform(0, 2, 400)])
    wall2 = np.column_stack([np.full(300, 8.0), np.linspace(-6, 6, 300), rng.uniform(0, 2, 300)])
    posts = np.vstack([np.column_stack([np.full(50, x), np.full(50, y), np.linspace(0, 2, 50)])
                       for x, y in [(-3, -4), (2, -5), (5, 2), (-6, 1)]])
    return np.vstack([wall, wall2, posts])


def test_icp_recovers_relative_pose_and_feeds_localizer():
    rng = np.random.default_rng(0)
    target = _scene(rng)
    true = Pose2(0.6, -0.3, 0.08)  # T_target_source
    inv = true.inverse()
    source = inv.transform_points(target) + rng.normal(0, 0.01, target.shape)
    res = icp_pose2(source, target, init=Pose2(0.5, -0.2, 0.05), voxel_m=0.1)
    assert res.converged
    assert res.delta.x_m == pytest.approx(0.6, abs=0.05)
    assert res.delta.y_m == pytest.approx(-0.3, abs=0.05)
    assert res.delta.yaw_rad == pytest.approx(0.08, abs=0.01)
    loc = Localizer()
    loc.initialize(0.0, (0.0, 0.0, 0.0), sigmas=(1e-3, 1e-3, 1e-3))
    loc.add_odometry(0.1, (0.5, -0.2, 0.05))  # drifted odometry
    loc.add_relative_pose(0, 1, res.delta, (0.01, 0.01, 0.002))
    e = loc.update()
    assert e.pose.x_m == pytest.approx(0.6, abs=0.06)


def test_icp_bad_input():
    with pytest.raises(InputError, match="source_points"):
        icp_pose2(np.zeros((2, 3)), np.zeros((10, 3)))
    with pytest.raises(InputError, match="target_points"):
        icp_pose2(np.zeros((10, 3)), np.full((10, 3), np.nan))


def test_above_local_ground_drops_sloped_ground_and_keeps_what_stands_on_it():
    # a 10 % slope (z = 0.1 x) sampled densely, a 1.5 m box standing on it at x in [4, 6]
    rng = np.random.default_rng(1)
    g = rng.uniform(-10, 10, (4000, 2))
    ground = np.column_stack([g, 0.1 * g[:, 0] + rng.normal(0, 0.02, len(g))])
    b = rng.uniform([4.0, -1.0, 0.0], [6.0, 1.0, 1.5], (500, 3))
    box = b + np.column_stack([np.zeros((500, 2)), 0.1 * b[:, 0]])
    keep = above_local_ground(np.vstack([ground, box]), cell_m=2.0, clearance_m=0.3)
    assert not keep[:len(ground)].any()  # a fixed cut at z > 0.3 would keep the slope beyond x = 3 m
    kb = keep[len(ground):]
    # relative to the lowest return of the 2 m column: the slope drops 0.2 m across it
    assert kb[b[:, 2] > 0.5].all() and not kb[b[:, 2] < 0.05].any()


def test_above_local_ground_bad_input_names_the_argument():
    with pytest.raises(InputError, match="cell_m"):
        above_local_ground(np.zeros((5, 3)), cell_m=0.0)
    with pytest.raises(InputError, match="clearance_m"):
        above_local_ground(np.zeros((5, 3)), clearance_m=-1.0)
    with pytest.raises(InputError, match="points"):
        above_local_ground(np.full((5, 3), np.inf))
    assert above_local_ground(np.zeros((0, 3))).shape == (0,)


@pytest.mark.parametrize("method", ["point_to_point", "point_to_plane", "generalized"])
def test_every_icp_method_recovers_the_relative_pose(method):
    rng = np.random.default_rng(0)
    target = _scene(rng)
    true = Pose2(0.6, -0.3, 0.08)
    source = true.inverse().transform_points(target) + rng.normal(0, 0.01, target.shape)
    res = icp_pose2(source, target, init=Pose2(0.5, -0.2, 0.05), voxel_m=0.1, method=method)
    assert res.converged and res.accepted
    assert (res.delta.x_m, res.delta.y_m) == (pytest.approx(0.6, abs=0.05), pytest.approx(-0.3, abs=0.05))
    assert res.delta.yaw_rad == pytest.approx(0.08, abs=0.01)


def test_match_keyframes_gates_on_the_guess_and_on_too_few_points():
    rng = np.random.default_rng(0)
    target = _scene(rng)
    true = Pose2(0.6, -0.3, 0.08)
    source = true.inverse().transform_points(target)
    ok = match_keyframes(source, target, Pose2(0.5, -0.2, 0.05))
    assert ok.accepted and ok.delta.yaw_rad == pytest.approx(0.08, abs=0.005)
    # a guess 0.25 rad off converges to the truth, 0.25 rad from the guess: beyond the yaw gate
    r = match_keyframes(source, target, Pose2(0.6, -0.3, 0.08 - 0.25))
    assert 0.25 > MAX_JUMP_YAW_RAD
    assert r.converged and r.delta.yaw_rad == pytest.approx(0.08, abs=0.005) and not r.accepted
    few = match_keyframes(source[:MIN_POINTS - 1], target, Pose2(0.5, -0.2, 0.05))
    assert not few.accepted and few.fitness == 0.0 and few.delta == Pose2(0.5, -0.2, 0.05)


def test_scan_match_config_rejects_bad_values_by_name():
    with pytest.raises(ConfigError, match="ScanMatchConfig.range_m must be > 0, got 0.0"):
        ScanMatchConfig(range_m=0.0)


def test_keyframe_points_drop_the_ground_rings_that_bias_icp_on_hills():
    """Two simulated scans 1 m apart on the ``mixed`` scenario's hillside (x ≈ 40 m of its
    route): with the ground kept by a fixed sensor-frame cut (z > −0.4 m, the matching before
    session 6) point-to-point ICP read this step 0.33 m short (−7.8 % over the route); with
    :func:`keyframe_points` the match is within 3 cm of the truth."""
    pytest.importorskip("open3d")
    from encomp.sim import load_scenario
    from encomp.sim.simulator import Simulator

    sim = Simulator(load_scenario("mixed"), seed=0)
    rng = np.random.default_rng(0)
    a = Pose2(40.48, 41.59, -0.107)
    b = a.compose(Pose2(1.0, 0.0, 0.0))
    sa = sim.lidar.scan(sim.world, a, rng).points_sensor
    sb = sim.lidar.scan(sim.world, b, rng).points_sensor
    r = match_keyframes(keyframe_points(sb), keyframe_points(sa), Pose2(0.9, 0.05, 0.0))
    assert r.accepted
    assert np.hypot(r.delta.x_m - 1.0, r.delta.y_m) < 0.03
