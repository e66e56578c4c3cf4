"""Fusion over time, rolling window, robot-centric crops and properties of the maps."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from encomp.geometry import Pose2
from encomp.grid import GridSpec
from encomp.perception import (CRITIC_LAYERS, FusedMap, PerceptionConfig, build_layers, critic_stack,
                               crop_layer, maps_from_points, process_scan, scan_stats)
from encomp.perception.synthetic import lattice_box, lattice_ground


def _two_scans():
    left = np.concatenate([lattice_ground(-10, 0, -10, 10, 0.1, exclude=[(-6, -4, -1, 1)]),
                           lattice_box(-6, -4, -1, 1, 0.0, 2.0, 0.1)])
    right = np.concatenate([lattice_ground(0, 10, -10, 10, 0.1, exclude=[(3, 3.4, -4, 4)]),
                            lattice_box(3, 3.4, -4, 4, 0.0, 1.5, 0.1)])
    return left, right


def _eq_nan(a, b):
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(np.nan_to_num(a), np.nan_to_num(b), rtol=0, atol=1e-12)


def test_fusion_of_two_scans_equals_one_scan_of_the_union():
    left, right = _two_scans()
    # the sensor position orients the cover push (COVER_PUSH_M), so both scans are taken from
    # the same spot (headings differ); the window does not move (recenter_m)
    # and the ground prior (which makes the order of scans matter) is off
    fused = FusedMap(size_m=20.0, resolution_m=0.5, ground_prior=False)
    fused.update(left, Pose2(0.5, 0, 0))
    fused.update(right, Pose2(0.5, 0, 1.0))
    union = FusedMap(size_m=20.0, resolution_m=0.5, ground_prior=False)
    union.update(np.concatenate([left, right]), Pose2(0.5, 0, 2.0))
    assert fused.grid.same_as(union.grid)
    for name, a in fused.stats.arrays().items():
        _eq_nan(a, getattr(union.stats, name))
    a, b = fused.to_multimap((8, 8)), union.to_multimap((8, 8))
    for name in a:
        _eq_nan(a[name], b[name])
    assert np.nansum(a["cover"] >= 0.5) > 0


def test_empty_scan_leaves_fused_map_unchanged():
    left, _ = _two_scans()
    fused = FusedMap(size_m=20.0, resolution_m=0.5)
    fused.update(left, Pose2(0, 0, 0))
    before = {k: v.copy() for k, v in fused.stats.arrays().items()}
    fused.update(np.zeros((0, 3)), Pose2(0, 0, 0))
    fused.update(np.full((5, 3), np.nan), Pose2(0, 0, 0))
    for k, v in fused.stats.arrays().items():
        np.testing.assert_array_equal(v, before[k])
    assert fused.n_scans == 3


def test_rolling_window_keeps_world_cells_and_bounds_memory():
    left, _ = _two_scans()
    fused = FusedMap(size_m=20.0, resolution_m=0.5, recenter_m=2.0)
    fused.update(left, Pose2(0, 0, 0))
    box_xy = np.array([-5.0, 0.0])
    h0 = fused.to_multimap().sample("height", box_xy)
    fused.update(np.zeros((0, 3)), Pose2(3.3, 1.2, 0))  # beyond recenter_m: the window moves
    assert fused.grid.shape == (40, 40)
    g = fused.grid
    assert g.x_min_m == pytest.approx(3.5 - 10) and g.y_min_m == pytest.approx(1.0 - 10)
    assert fused.to_multimap().sample("height", box_xy) == pytest.approx(h0)
    fused.update(np.zeros((0, 3)), Pose2(100, 100, 0))  # far away: everything forgotten
    assert np.all(np.isnan(fused.to_multimap()["height"]))


def test_points_outside_the_window_are_skipped_and_counted():
    fused = FusedMap(size_m=10.0, resolution_m=0.5)
    pts = np.concatenate([lattice_ground(-5, 5, -5, 5, 0.5), [[50.0, 50.0, 0.0], [-60, 0, 1]]])
    fused.update(pts, Pose2(0, 0, 0))
    assert fused.stats.n_outside == 2
    assert fused.stats.n_all.sum() == len(pts) - 2


@pytest.mark.parametrize("H, xy", [(8, (0.0, 0.0)), (9, (0.25, -0.25)), (16, (1.0, 2.0))])
def test_crop_rotated_by_90_deg_equals_rotated_crop(H, xy):
    rng = np.random.default_rng(0)
    grid = GridSpec(-10, -10, 0.5, (40, 40))
    layer = rng.normal(size=grid.shape)
    for yaw in (0.0, 0.7, -2.0):
        a = crop_layer(layer, grid, Pose2(*xy, yaw), (H, H))
        b = crop_layer(layer, grid, Pose2(*xy, yaw + math.pi / 2), (H, H))
        if yaw == 0.0:
            np.testing.assert_array_equal(b, np.rot90(a, -1))
        else:  # off right angles nearest-cell sampling is only approximately a rotation
            assert np.mean(b == np.rot90(a, -1)) > 0.8


def test_crop_at_zero_yaw_is_the_map_window():
    grid = GridSpec(-10, -10, 0.5, (40, 40))
    layer = np.arange(1600.0).reshape(40, 40)
    a = crop_layer(layer, grid, Pose2(0.0, 0.0, 0.0), (8, 8))
    np.testing.assert_array_equal(a, layer[16:24, 16:24])
    # heading +y: rows (forward) run along world +y, columns (left) along world -x:
    # b[u, v] = layer[23 - v, 16 + u]
    b = crop_layer(layer, grid, Pose2(0.0, 0.0, math.pi / 2), (8, 8))
    np.testing.assert_array_equal(b[:, 4], layer[19, 16:24])
    np.testing.assert_array_equal(b[0, :], layer[23:15:-1, 16])


def test_rotated_world_gives_same_crop():
    """Rotating the world map by 90° about the robot and the robot with it leaves the crop unchanged."""
    rng = np.random.default_rng(1)
    grid = GridSpec(-10, -10, 0.5, (40, 40))
    layer = rng.normal(size=grid.shape)
    a = crop_layer(layer, grid, Pose2(0, 0, 0.0), (12, 12))
    b = crop_layer(np.rot90(layer, 1), grid, Pose2(0, 0, math.pi / 2), (12, 12))
    np.testing.assert_array_equal(a, b)


def test_critic_stack_shape_and_known_channel():
    left, right = _two_scans()
    fused = FusedMap(size_m=20.0, resolution_m=0.5)
    fused.update(left, Pose2(-2, 0, 0))
    mm = fused.to_multimap(goal_xy_m=(8, 8))
    s = critic_stack(mm, Pose2(-2, 0, 0.3), shape=(32, 32))
    assert s.shape == (len(CRITIC_LAYERS) + 1, 32, 32) and s.dtype == np.float32
    assert np.all(np.isfinite(s))
    known = s[-1]
    assert 0 < known.mean() < 1  # the right half was never scanned
    assert np.all(s[0][known == 0] == 0)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(0, 400), spread=st.floats(0.5, 20.0))
def test_property_cover_in_unit_interval_and_height_is_cell_max(seed, n, spread):
    rng = np.random.default_rng(seed)
    pts = np.column_stack([rng.uniform(-spread, spread, (n, 2)), rng.exponential(1.0, n) * rng.choice([0, 1, 3], n)])
    grid = GridSpec(-5, -5, 0.5, (20, 20))
    mm = maps_from_points(pts, grid)
    c = mm["cover"]
    assert np.all((c[np.isfinite(c)] >= 0) & (c[np.isfinite(c)] <= 1))
    s = mm["shelter"]
    assert np.all((s[np.isfinite(s)] >= 0) & (s[np.isfinite(s)] <= 1))
    expect = np.full(grid.shape, -np.inf)
    ij = grid.world_to_cell(pts)
    ok = grid.in_bounds(ij)
    np.maximum.at(expect, (ij[ok, 0], ij[ok, 1]), pts[ok, 2])
    expect[np.isinf(expect)] = np.nan
    _eq_nan(mm["height"], expect)


@pytest.mark.parametrize("prior", [True, False])
def test_ground_prior_from_earlier_scans(prior):
    """A patch floating 3 m up, seen alone (its ground shadowed), is ground for a lone
    scan but not once the ground under it was fused from an earlier scan."""
    fused = FusedMap(size_m=30.0, resolution_m=0.5, ground_prior=prior)
    fused.update(lattice_ground(-15, 15, -15, 15, 0.25), Pose2(0, 0, 0))
    patch = lattice_ground(2, 6, 2, 6, 0.2) + [0.0, 0.0, 3.0]
    res = fused.update(patch, Pose2(0, 0, 0))
    assert res.ground.is_ground.any() != prior
