import numpy as np
import pytest

from encomp.errors import InputError
from encomp.geometry import Pose2
from encomp.localization import Localizer, icp_pose2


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
