"""Thin round cover objects (trunks) as fitted discs, the cluster height window and the
ground-excluding cover density: hand-checkable clouds and bad input."""
import math

import numpy as np
import pytest

from encomp.errors import ConfigError
from encomp.geometry import Pose2
from encomp.grid import GridSpec
from encomp.perception import (ClusterConfig, CoverConfig, FusedMap, PerceptionConfig, build_layers, process_scan)
from encomp.perception.columns import find_columns
from encomp.perception.layers import GROUND_WEIGHT, CellStats
from encomp.perception.synthetic import lattice_ground

GRID_D = 0.5


def trunk_face(cx, cy, r, ox, oy, z0=0.0, z1=1.8, dz=0.05, dang_deg=3.0):
    """Points on the part of a vertical cylinder's surface that faces the sensor at (ox, oy)."""
    toward = math.atan2(oy - cy, ox - cx)
    ang = np.radians(np.arange(-80.0, 80.0 + 1e-9, dang_deg)) + toward
    zs = np.arange(z0 + dz, z1 + 1e-9, dz)
    A, Z = np.meshgrid(ang, zs)
    return np.column_stack([cx + r * np.cos(A).ravel(), cy + r * np.sin(A).ravel(), Z.ravel()])


def trunk_scene(cx=5.25, cy=5.25, r=0.3):
    ground = lattice_ground(-2, 9, -2, 9, 0.1, exclude=[(cx - r, cx + r, cy - r, cy + r)])
    # what a LiDAR at the origin returns: no ground in the trunk's shadow
    d = math.hypot(cx, cy)
    off = np.abs(np.arctan2(ground[:, 1], ground[:, 0]) - math.atan2(cy, cx))
    shadow = (off <= math.asin(min(r / d, 1.0))) & (np.hypot(ground[:, 0], ground[:, 1]) >= d - r)
    return np.concatenate([ground[~shadow], trunk_face(cx, cy, r, 0.0, 0.0)])


def fused_cover(points, config=PerceptionConfig()):
    fm = FusedMap(size_m=20.0, resolution_m=GRID_D, config=config, center_xy_m=(5.0, 5.0))
    fm.update(points, Pose2(0.0, 0.0, 0.0))
    return fm, fm.to_multimap()


def test_trunk_in_one_cell_is_one_cover_cell_not_its_neighbours():
    # r = 0.3 m centred in a 0.5 m cell: that cell is ~96 % inside the trunk, each
    # edge neighbour ~5 %: only the centre cell is cover (the face crosses the neighbours).
    pts = trunk_scene()
    fm, mm = fused_cover(pts)
    lab = np.nan_to_num(mm["cover"]) >= 0.5
    ij = fm.grid.world_to_cell(np.array([5.25, 5.25]))
    expect = np.zeros(fm.grid.shape, bool)
    expect[ij[0], ij[1]] = True
    np.testing.assert_array_equal(lab, expect)
    # without the column fit the face's points spill into the neighbour cells
    _, mm0 = fused_cover(pts, PerceptionConfig(cover=CoverConfig(column_max_radius_m=0.0)))
    assert np.count_nonzero(np.nan_to_num(mm0["cover"]) >= 0.5) > 1


def test_find_columns_fits_the_trunk_circle():
    res = process_scan(trunk_scene(cx=4.0, cy=6.0, r=0.25))
    cols = find_columns(res, (0.0, 0.0))
    assert len(cols.radius_m) == 1
    assert cols.radius_m[0] == pytest.approx(0.25, abs=0.01)
    np.testing.assert_allclose(cols.center_xy_m[0], [4.0, 6.0], atol=0.01)
    assert cols.point_mask.sum() == cols.n_points[0] > 0
    assert np.all(res.is_cover[cols.point_mask])


def test_concave_arc_and_straight_wall_are_not_columns():
    ground = lattice_ground(-2, 9, -2, 9, 0.1)
    # a sensor inside the circle sees its concave side: the centre is not beyond the points
    inside = trunk_face(5.0, 5.0, 0.5, 5.0 + 10.0, 5.0)  # face toward a far point...
    res = process_scan(np.concatenate([ground, inside]))
    assert res.is_cover.any()
    assert len(find_columns(res, (15.0, 5.0)).radius_m) == 1  # convex side: a column
    assert len(find_columns(res, (5.0, 5.0)).radius_m) == 0  # ...but seen from the centre
    xs = np.arange(3.0, 4.0, 0.03)
    zs = np.arange(0.05, 1.8, 0.05)
    X, Z = np.meshgrid(xs, zs)
    # a 1 m wall, 0.1 m thick (its points on both faces)
    wall = np.column_stack([X.ravel(), 5.0 + 0.1 * (np.arange(X.size) % 2), Z.ravel()])
    res = process_scan(np.concatenate([ground, wall]))
    assert res.is_cover.any()
    assert len(find_columns(res, (3.5, 0.0)).radius_m) == 0


def test_a_wide_round_object_is_not_a_column():
    res = process_scan(trunk_scene(cx=5.0, cy=5.0, r=1.0))
    assert len(find_columns(res, (0.0, 0.0)).radius_m) == 0  # radius above column_max_radius_m
    cfg = PerceptionConfig(cover=CoverConfig(column_max_radius_m=1.5))
    assert len(find_columns(res, (0.0, 0.0), cfg).radius_m) == 1


def test_no_columns_without_cover_or_when_disabled():
    res = process_scan(lattice_ground(-2, 2, -2, 2, 0.1))
    cols = find_columns(res, (0.0, 0.0))
    assert len(cols.radius_m) == 0 and cols.point_mask.shape == (len(res.points),) and not cols.point_mask.any()
    res = process_scan(trunk_scene())
    off = PerceptionConfig(cover=CoverConfig(column_max_radius_m=0.0))
    assert len(find_columns(res, (0.0, 0.0), off).radius_m) == 0


def _stats_one_cell(n_band, n_cover, n_band_ground):
    g = GridSpec(0.0, 0.0, 1.0, (1, 3))
    s = CellStats.empty(g)
    s.n_all[:] = [n_band[0], n_band[1], 0]
    s.n_band[0, :] = n_band + [0]
    s.n_cover[0, :] = n_cover + [0]
    s.n_band_ground[0, :] = n_band_ground + [0]
    return s


def test_cover_density_weighs_the_ground_points_of_the_band():
    # cell 0: one cover point over three ground points (a bush over the ground it
    # overhangs); cell 1: ground only; cell 2: nothing (unobserved -> NaN).
    # ground weight w = 0.3: c = 1 / (4 - (1 - w)·3) = 1 / 1.9
    assert GROUND_WEIGHT == 0.3
    s = _stats_one_cell([4, 3], [1, 0], [3, 3])
    c = build_layers(s)["cover"][0]
    np.testing.assert_allclose(c[:2], [1 / 1.9, 0.0])
    assert np.isnan(c[2])


def test_cluster_height_window_leaves_canopy_and_low_clutter_unclustered():
    ground = lattice_ground(-3, 3, -3, 3, 0.1)
    g = np.random.default_rng(0)
    canopy = np.column_stack([g.uniform(-1, 1, 400), g.uniform(-1, 1, 400), g.uniform(4.0, 5.0, 400)])
    low = np.column_stack([g.uniform(1.5, 2.5, 50), g.uniform(1.5, 2.5, 50), np.full(50, 0.26)])
    res = process_scan(np.concatenate([ground, canopy, low]))
    ng = ~res.ground.is_ground
    hag = res.ground.height_above_ground_m[ng]
    lab = res.clusters.labels
    assert np.all(lab[hag > 3.0] == -1) and np.all(lab[hag < 0.3] == -1)
    assert res.n_cover_objects == 0 and not res.is_cover.any()
    # the paper's literal clustering (no window) makes the canopy one cluster
    lit = process_scan(np.concatenate([ground, canopy, low]),
                       PerceptionConfig(cluster=ClusterConfig(min_height_m=0.0, max_height_m=math.inf)))
    assert lit.clusters.n_clusters >= 1 and np.all(lit.clusters.labels[lit.ground.height_above_ground_m[
        ~lit.ground.is_ground] > 3.0] >= 0)


@pytest.mark.parametrize("kw", [dict(column_max_radius_m=-1.0), dict(column_max_radius_m=float("nan"))])
def test_bad_column_config(kw):
    with pytest.raises(ConfigError, match=next(iter(kw))):
        CoverConfig(**kw)


@pytest.mark.parametrize("kw", [dict(max_height_m=0.2, min_height_m=0.3), dict(max_height_m=float("nan")),
                                dict(max_height_m="high"), dict(min_height_m=-0.1)])
def test_bad_cluster_height_window(kw):
    with pytest.raises(ConfigError, match="height_m"):
        ClusterConfig(**kw)


def canopy_plate_scene():
    ground = lattice_ground(-3, 3, -3, 3, 0.1)
    xs = np.arange(-0.95, 1.0, 0.1)
    X, Y = np.meshgrid(xs, xs)
    plate = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, 3.0)])
    return np.concatenate([ground, plate, plate + [0.0, 0.0, 0.4]])


def test_underside_is_the_canopy_base_and_the_space_below_is_traversable():
    from encomp.perception import maps_from_points

    g = GridSpec(-3.0, -3.0, 0.5, (12, 12))
    mm = maps_from_points(canopy_plate_scene(), g)
    under, height, trav = mm["underside"], mm["height"], mm["traversable"]
    X, Y = g.cell_centers()
    inside = (np.abs(X) < 1.0) & (np.abs(Y) < 1.0)
    np.testing.assert_allclose(under[inside], 3.0)
    np.testing.assert_allclose(height[inside], 3.4)  # the height map stays max z
    assert np.all(np.isnan(under[~inside]))
    assert np.all(trav == 1.0)  # overhang 3 m up: not an obstacle
    assert np.all(np.isnan(mm["cover"][inside]) | (mm["cover"][inside] == 0.0))


def test_underside_fuses_as_the_minimum():
    pts = canopy_plate_scene()
    low = pts.copy()
    low[:, 2] = np.where(pts[:, 2] > 2.5, pts[:, 2] - 0.5, pts[:, 2])
    fm = FusedMap(size_m=6.0, resolution_m=0.5, ground_prior=False)
    fm.update(pts, Pose2(0.0, 0.0, 0.0))
    fm.update(low, Pose2(0.0, 0.0, 0.0))
    u = fm.to_multimap()["underside"]
    assert np.nanmin(u) == pytest.approx(2.5) and np.nanmax(u) == pytest.approx(2.5)


def test_bad_origin_and_sensor_height():
    from encomp.errors import InputError
    from encomp.perception import GroundConfig

    with pytest.raises(InputError, match="origin_m"):
        process_scan(lattice_ground(-1, 1, -1, 1, 0.1), origin_m=(0.0, float("nan"), 0.6))
    with pytest.raises(InputError, match="origin_m"):
        process_scan(lattice_ground(-1, 1, -1, 1, 0.1), origin_m=(0.0, 0.6))
    with pytest.raises(ConfigError, match="sensor_height_m"):
        GroundConfig(sensor_height_m=0.0)


@pytest.mark.parametrize("cover_blocks", [True, False])
def test_cover_cells_block_traversability(cover_blocks):
    # a 5x5 grid at 1 m: the centre cell holds cover points and ground only (a bush whose
    # body was not seen at robot height), every cell has flat ground
    from encomp.perception import TraversabilityConfig

    g = GridSpec(0.0, 0.0, 1.0, (5, 5))
    s = CellStats.empty(g)
    s.n_all[:] = 4
    s.g_n[:] = 3
    s.g_sum[:] = 0.0
    s.n_band[:] = 3
    s.n_band_ground[:] = 3
    s.n_band[2, 2] = 4
    s.n_cover[2, 2] = 1
    cfg = PerceptionConfig(traversability=TraversabilityConfig(cover_blocks=cover_blocks))
    mm = build_layers(s, cfg)
    assert mm["cover"][2, 2] == pytest.approx(1 / 1.9)  # 1 / (4 - 0.7·3): a cover cell (>= 0.5)
    trav = mm["traversable"]
    if cover_blocks:
        expect = np.ones((5, 5))
        # r = 0.3 m: the neighbours' centres are 0.5 m from the blocked cell, so the
        # inflation (centres within r of the cell's area) stays in the cell
        expect[2, 2] = 0.0
        np.testing.assert_array_equal(trav, expect)
    else:
        assert np.all(trav == 1.0)
