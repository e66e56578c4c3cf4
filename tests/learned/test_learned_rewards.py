"""The paper's reward terms on hand-made maps, goal relabelling and actions from odometry."""
import math

import numpy as np
import pytest

from encomp.errors import InputError
from encomp.geometry import Pose2
from encomp.grid import GridSpec
from encomp.maps import MultiMap
from learned.observe import Rigid2, action_from_path, action_from_poses, arc_points, robot_centric_crop
from learned.rewards import RewardConfig, disc_cells, reward_terms
from learned.spec import ObservationSpec


def _maps(**layers):
    g = GridSpec(0.0, 0.0, 1.0, (20, 20))
    base = {k: np.zeros(g.shape) for k in ("cover", "tau", "height")}
    base.update(layers)
    return MultiMap(g, base)


CFG = RewardConfig(robot_radius_m=0.1, cover_layers=("cover",))


def test_goal_term_is_distance_progress():
    mm = _maps()
    rt = reward_terms(mm, Pose2(2.5, 2.5), Pose2(4.5, 2.5), (2.0, 0.0), (12.5, 2.5), 1.0, CFG)
    assert rt.goal == pytest.approx(1.0 * 2.0)
    assert rt.cover == 0 and rt.threat == 0 and rt.collision == 0


def test_cover_term_sums_swept_cells():
    cover = np.zeros((20, 20))
    cover[3:6, 2] = 0.4  # cells x in [3, 6) on row y in [2, 3)
    mm = _maps(cover=cover)
    # drive from x=2.5 to 6.5 along y = 2.5: sweeps cells i = 2..6 at j = 2
    rt = reward_terms(mm, Pose2(2.5, 2.5), Pose2(6.5, 2.5), (4.0, 0.0), (12.5, 2.5), 1.0, CFG)
    assert rt.cover == pytest.approx(0.5 * 3 * 0.4)


def test_threat_term_uses_occupied_cells_of_s_only():
    tau = np.zeros((20, 20))
    tau[2, 2] = 1.0
    tau[5, 2] = 1.0  # on the way, but not where the robot is in s
    mm = _maps(tau=tau)
    rt = reward_terms(mm, Pose2(2.5, 2.5), Pose2(6.5, 2.5), (4.0, 0.0), (12.5, 2.5), 1.0, CFG)
    assert rt.threat == pytest.approx(-1.5 * 1.0)


def test_collision_term_when_swept_height_exceeds_hmax():
    h = np.zeros((20, 20))
    h[5, 2] = 1.0
    mm = _maps(height=h)
    hit = reward_terms(mm, Pose2(2.5, 2.5), Pose2(6.5, 2.5), (4.0, 0.0), (12.5, 2.5), 1.0, CFG)
    miss = reward_terms(mm, Pose2(2.5, 8.5), Pose2(6.5, 8.5), (4.0, 0.0), (12.5, 8.5), 1.0, CFG)
    assert hit.collision == -5.0 and miss.collision == 0.0
    assert hit.total == pytest.approx(hit.goal - 5.0)


def test_rewards_follow_an_augmentation_transform():
    tau = np.zeros((20, 20))
    tau[12, 12] = 1.0
    mm = _maps(tau=tau)
    # the map moved by +10 m in x and y: the threat now sits where the robot is
    A = Rigid2(0.0, -10.0, -10.0)
    rt = reward_terms(mm, Pose2(2.5, 2.5), Pose2(2.5, 2.5), (0.0, 0.0), (12.5, 2.5), 1.0, CFG, transform=A)
    assert rt.threat == pytest.approx(-1.5)


def test_reward_rejects_nan_action():
    with pytest.raises(InputError, match="action"):
        reward_terms(_maps(), Pose2(2.5, 2.5), Pose2(3.5, 2.5), (float("nan"), 0.0), (12.5, 2.5), 1.0, CFG)


def test_disc_cells_edge():
    g = GridSpec(0.0, 0.0, 1.0, (4, 4))
    cells = disc_cells(g, np.array([[0.5, 0.5]]), 0.1)
    assert cells.tolist() == [[0, 0]]
    assert len(disc_cells(g, np.array([[-5.0, -5.0]]), 0.1)) == 0


@pytest.mark.parametrize("v,w", [(1.0, 0.0), (1.5, 0.7), (0.5, -1.2), (0.0, 1.0)])
def test_action_from_poses_inverts_the_arc(v, w):
    p0 = Pose2(3.0, -2.0, 0.4)
    end = arc_points(p0, v, w, 1.0, 0.05)[-1]
    p1 = Pose2(end[0], end[1], p0.yaw_rad + w * 1.0)
    a = action_from_poses(p0, p1, 1.0)
    assert a.v_mps == pytest.approx(v, abs=1e-6) and a.omega_radps == pytest.approx(w, abs=1e-6)


def test_action_from_path_straight_left_behind():
    p = Pose2(0.0, 0.0, 0.0)
    v, w = action_from_path(np.array([[0.0, 0.0], [10.0, 0.0]]), p)
    assert (v, w) == (pytest.approx(1.0), pytest.approx(0.0))
    v, w = action_from_path(np.array([[0.0, 0.0], [0.0, 10.0]]), p, speed_mps=1.0)
    assert w > 0  # path to the left: turn CCW
    v, w = action_from_path(np.array([[0.0, 0.0], [-10.0, 0.5]]), p)
    assert v == 0.0 and abs(w) == pytest.approx(1.5)
    with pytest.raises(InputError, match="path_xy"):
        action_from_path(np.zeros((0, 2)), p)


def test_action_from_path_follows_arc_curvature():
    # points on a circle of radius 2 to the left, tangent to the heading at the origin
    th = np.linspace(0, 1.0, 50)
    path = np.stack([2 * np.sin(th), 2 - 2 * np.cos(th)], 1)
    v, w = action_from_path(path, Pose2(0, 0, 0), speed_mps=1.0)
    assert w / v == pytest.approx(0.5, rel=0.02)


def test_crop_is_robot_centric():
    cover = np.zeros((20, 20))
    cover[15, 10] = 1.0  # centre (15.5, 10.5): offset (5.5, 0.5) m from the robot at (10, 10)
    mm = _maps(cover=cover)
    spec = ObservationSpec(crop_cells=16, crop_resolution_m=1.0)  # crop cell k centre: k + 0.5 - 8 m
    facing_east = robot_centric_crop(mm, Pose2(10.0, 10.0, 0.0), spec)
    facing_north = robot_centric_crop(mm, Pose2(10.0, 10.0, math.pi / 2), spec)
    assert np.argwhere(facing_east[0] > 0).tolist() == [[13, 8]]  # 5.5 m ahead, 0.5 m left
    # facing north, that cell is 0.5 m ahead and 5.5 m to the right (-y)
    assert np.argwhere(facing_north[0] > 0).tolist() == [[8, 2]]


def test_collision_reads_the_traversability_layer():
    """With perception's ``traversable`` layer, a swept cell marked 0 is a collision; NaN (unknown) is not."""
    import numpy as np

    from encomp.geometry import Pose2
    from encomp.grid import GridSpec
    from encomp.maps import MultiMap
    from learned.rewards import RewardConfig, reward_terms

    g = GridSpec(0.0, 0.0, 0.5, (40, 40))
    trav = np.ones(g.shape)
    trav[g.world_to_cell(np.array([11.0, 10.0]))[0], :] = 0.0  # a wall 1 m ahead
    base = dict(cover=np.zeros(g.shape), tau=np.zeros(g.shape), height=np.zeros(g.shape))
    p0, p1 = Pose2(10.0, 10.0, 0.0), Pose2(11.5, 10.0, 0.0)
    hit = reward_terms(MultiMap(g, dict(base, traversable=trav)), p0, p1, (1.5, 0.0), (15.0, 10.0), 1.0)
    assert hit.collision == -5.0
    unknown = np.where(trav == 0, np.nan, trav)
    free = reward_terms(MultiMap(g, dict(base, traversable=unknown)), p0, p1, (1.5, 0.0), (15.0, 10.0), 1.0)
    assert free.collision == 0.0
    # the latest scan's layer wins over the fused one
    both = reward_terms(MultiMap(g, dict(base, traversable=trav, traversable_scan=np.ones(g.shape))), p0, p1,
                        (1.5, 0.0), (15.0, 10.0), 1.0)
    assert both.collision == 0.0
    # without the layer: the height rule (flat ground: no collision)
    legacy = reward_terms(MultiMap(g, base), p0, p1, (1.5, 0.0), (15.0, 10.0), 1.0, RewardConfig(collision_layers=()))
    assert legacy.collision == 0.0
