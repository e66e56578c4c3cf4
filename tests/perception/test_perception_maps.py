"""Hand-checkable clouds through the perception pipeline (box on flat ground, slopes)."""
import math

import numpy as np
import pytest

from encomp.grid import GridSpec
from encomp.perception import (GroundConfig, PerceptionConfig, TraversabilityConfig, build_layers, maps_from_points,
                               process_scan, scan_stats, segment_ground)
from encomp.perception.synthetic import Terrain, lattice_box, lattice_ground

GRID = GridSpec(-5.0, -5.0, 0.5, (20, 20))


def box_scene(height_m=1.0):
    ground = lattice_ground(-5, 5, -5, 5, 0.1, exclude=[(0.0, 1.0, 0.0, 1.0)])
    box = lattice_box(0.02, 0.98, 0.02, 0.98, 0.0, height_m, 0.1)
    return np.concatenate([ground, box])


def test_box_on_flat_ground_exact_cover_cells_and_heights():
    mm = maps_from_points(box_scene(), GRID, goal_xy_m=(4.0, 4.0))
    cover = mm["cover"]
    assert np.all(np.isfinite(cover)), "every cell of the lattice cloud is observed"
    # box x, y in [0.02, 0.98] -> cells i, j in {10, 11}
    expect = np.zeros(GRID.shape, bool)
    expect[10:12, 10:12] = True
    np.testing.assert_array_equal(cover >= 0.5, expect)
    assert np.all(cover[~expect] == 0.0)
    h = mm["height"]
    np.testing.assert_allclose(h[expect], 1.0, atol=1e-12)
    np.testing.assert_allclose(h[~expect], 0.0, atol=1e-12)


def test_box_blocks_its_cells_and_the_robot_radius_around_them():
    mm = maps_from_points(box_scene(), GRID)
    trav = mm["traversable"]
    blocked = trav == 0
    expect = np.zeros(GRID.shape, bool)
    expect[9:13, 10:12] = True   # box cells + one cell either side along x (r=0.3 m > 0.25 m)
    expect[10:12, 9:13] = True   # ... and along y; diagonal corners are 0.35 m away: free
    np.testing.assert_array_equal(blocked, expect)
    assert np.all(trav[~expect] == 1.0)


@pytest.mark.parametrize("min_height_m, z_min", [(0.0, 0.25), (0.3, 0.35)])
def test_box_is_one_cover_cluster_with_paper_quantities(min_height_m, z_min):
    from encomp.perception import ClusterConfig, PerceptionConfig

    cfg = PerceptionConfig(cluster=ClusterConfig(min_height_m=min_height_m))
    res = process_scan(box_scene(), cfg)
    st = res.cluster_stats
    assert res.n_cover_objects == 1
    k = int(np.flatnonzero(st.is_cover)[0])
    # the lowest rows (within the 0.2 m ground tolerance) are ground and rows below
    # ClusterConfig.min_height_m are not clustered: min z 0.35, max 1.0; with no height
    # window the 0.25 m row joins the cluster (min z 0.25)
    h = 1.0 - z_min
    assert st.height_m[k] == pytest.approx(h)
    assert st.volume_m3[k] == pytest.approx(0.96 * 0.96 * h)
    assert st.density_per_m3[k] == pytest.approx(st.n_points[k] / st.volume_m3[k])


def test_goal_layers_paper_definition():
    mm = maps_from_points(box_scene(), GRID, goal_xy_m=(4.0, 4.0))
    X, Y = GRID.cell_centers()
    d = np.hypot(X - 4, Y - 4)
    np.testing.assert_allclose(mm["goal_dist"], d / d.max())
    assert mm["goal_dist"].min() >= 0 and mm["goal_dist"].max() == pytest.approx(1.0)
    np.testing.assert_allclose(mm["goal_angle"], np.arctan2(Y - 4, X - 4))


@pytest.mark.parametrize("slope_deg, traversable", [(10.0, True), (19.0, True), (28.0, False)])
def test_slope_without_objects_no_cover_traversable_where_slope_allows(slope_deg, traversable):
    t = Terrain(slope_x=math.tan(math.radians(slope_deg)))
    pts = lattice_ground(-5, 5, -5, 5, 0.1, terrain=t)
    # the default cone test cuts terrain steeper than 20°: widen it for the steep case
    cfg = PerceptionConfig(ground=GroundConfig(cone_slope_deg=35.0))
    res = process_scan(pts, cfg)
    assert res.ground.is_ground.all()
    assert res.n_cover_objects == 0
    mm = build_layers(scan_stats(res, GRID), cfg)
    assert np.all(mm["cover"] == 0.0)
    assert np.all(mm["traversable"] == (1.0 if traversable else 0.0))


def test_default_cone_cuts_long_steep_slopes_documented_limitation():
    t = Terrain(slope_x=math.tan(math.radians(28.0)))
    res = process_scan(lattice_ground(-5, 5, -5, 5, 0.1, terrain=t))
    assert not res.ground.is_ground.all()


@pytest.mark.parametrize("hills, cone_deg", [
    (((0.0, 0.0, 2.0, 6.0), (8.0, -6.0, 1.5, 5.0)), 20.0),   # up to ~17°: default config
    (((0.0, 0.0, 3.0, 4.0), (8.0, -6.0, 2.0, 3.0)), 35.0),   # up to ~30°: cone widened
])
def test_hills_are_ground_and_boxes_on_them_are_not(hills, cone_deg):
    t = Terrain(0.0, 0.1, -0.05, hills)
    cfg = PerceptionConfig(ground=GroundConfig(cone_slope_deg=cone_deg))
    rng = np.random.default_rng(3)
    ground = lattice_ground(-15, 15, -15, 15, 0.2, terrain=t, exclude=[(4, 6, 4, 6)])
    z0 = float(t.height(5.0, 5.0))
    box = lattice_box(4.0, 6.0, 4.0, 6.0, z0 - 0.1, 2.0, 0.1)
    pts = np.concatenate([ground, box]) + rng.normal(0, 0.01, (len(ground) + len(box), 3))
    g = segment_ground(pts, cfg.ground)
    n = len(ground)
    assert g.is_ground[:n].mean() > 0.995
    hag = box[:, 2] - t.height(box[:, 0], box[:, 1])  # height above the true terrain
    # the box stands level on a slope, so its downhill face floats a little: allow 0.6 m
    assert not g.is_ground[n:][hag > 0.6].any()
    res = process_scan(pts, cfg)
    assert res.n_cover_objects == 1


def test_steep_slope_config_blocks_gentle_slope_when_limit_lowered():
    t = Terrain(slope_x=math.tan(math.radians(10.0)))
    pts = lattice_ground(-5, 5, -5, 5, 0.1, terrain=t)
    cfg = PerceptionConfig(traversability=TraversabilityConfig(max_slope_deg=5.0))
    mm = maps_from_points(pts, GRID, cfg)
    assert np.all(mm["traversable"] == 0.0)


def test_step_in_ground_is_blocked():
    # a 0.5 m terrace edge at x = 0: the step shows as a steep slope across the robot
    pts = lattice_ground(-5, 5, -5, 5, 0.1)
    pts[pts[:, 0] > 0, 2] += 0.5
    mm = maps_from_points(pts, GRID)
    trav = mm["traversable"]
    assert np.all(trav[9:11, :] == 0.0)
    assert np.all(trav[:7, :] == 1.0) and np.all(trav[13:, :] == 1.0)


def test_unobserved_cells_are_nan_not_zero():
    pts = lattice_ground(-5, 0, -5, 5, 0.1)  # only the western half
    mm = maps_from_points(pts, GRID)
    for name in ("height", "cover", "traversable", "shelter", "ground"):
        assert np.all(np.isnan(mm[name][10:, :])), name
        assert np.all(np.isfinite(mm[name][:10, :])), name


def test_shelter_spreads_cover_over_radius():
    mm = maps_from_points(box_scene(), GRID)
    s = mm["shelter"]
    assert np.all((s >= 0) & (s <= 1))
    cover_cells = mm["cover"] >= 0.5
    assert np.all(s[cover_cells] == pytest.approx(mm["cover"][cover_cells]))
    # cell (13, 10) is two cells (1 m) from the nearest box cell (11, 10): c·(1 − 1/2)
    assert s[13, 10] == pytest.approx(mm["cover"][11, 10] * 0.5)
    assert s[0, 0] == 0.0  # observed, no cover within 2 m


def test_traversability_of_a_ground_and_obstacle_grid():
    from encomp.perception import traversability

    g = GridSpec(0.0, 0.0, 0.5, (8, 8))
    ground = np.zeros(g.shape)
    ground[0, 0] = np.nan  # unobserved, no obstacle: unknown
    ground[:, 6:] = 0.5  # a 0.5 m step between columns 5 and 6
    obst = np.full(g.shape, -np.inf)
    obst[3, 2] = 0.4  # a body-height obstacle
    obst[5, 2] = 0.1  # below the 0.2 m step: drivable
    trav = traversability(g, ground, obst)
    assert np.isnan(trav[0, 0])
    # r = 0.3 m at 0.5 m cells: the obstacle's cell and its four edge neighbours (centres 0.5 m away)
    expect = np.ones(g.shape)
    expect[0, 0] = np.nan
    expect[3, 1:4] = 0.0
    expect[2:5, 2] = 0.0
    # the step is a slope of 0.5 m over a 1 m baseline (one cell each side): the cells either side
    # block, inflated into the next columns (4 and 7)
    expect[:, 4:8] = 0.0
    np.testing.assert_array_equal(trav, expect)
