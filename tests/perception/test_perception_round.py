"""Round cover objects completed from their visible arc (``CoverConfig.round_max_radius_m``):
hand-checkable clouds (a half-seen cylinder gives its full disc; a wall face, a box corner and
a canopy over visible ground are not completed) and bad config."""
import math

import numpy as np
import pytest

from encomp.errors import ConfigError
from encomp.geometry import Pose2
from encomp.perception import CoverConfig, FusedMap, process_scan
from encomp.perception.columns import find_columns
from encomp.perception.round_objects import find_round_objects, seen_beneath
from encomp.perception.synthetic import lattice_ground

from tests.perception.test_perception_columns import trunk_face
from tests.perception.test_perception_overhang import AZ, bush, cast, fuse

from tests.perception._configs import EXTENSIONS_OFF, with_cover

ON = with_cover(round_max_radius_m=2.5)  # round completion alone
OFF = EXTENSIONS_OFF


def shadowed(ground, blocker_xy, d_min):
    """Drop the ground points a LiDAR at the origin cannot see behind a blocker (angular
    interval of the blocker's points, farther than ``d_min``)."""
    az = np.arctan2(blocker_xy[:, 1], blocker_xy[:, 0])
    a = np.arctan2(ground[:, 1], ground[:, 0])
    hide = (a >= az.min()) & (a <= az.max()) & (np.hypot(ground[:, 0], ground[:, 1]) >= d_min)
    return ground[~hide]


def cylinder_scene(cx=6.25, cy=0.25, r=1.0):
    # the near half of a 1.5 m drum of radius 1 m, 6.25 m from a sensor at the origin
    face = trunk_face(cx, cy, r, 0.0, 0.0, z1=1.5, dang_deg=1.0)
    face = face[np.hypot(face[:, 0], face[:, 1]) <= math.hypot(cx, cy)]  # the visible half only
    ground = lattice_ground(-2, 12, -6, 6, 0.1, exclude=[(cx - r, cx + r, cy - r, cy + r)])
    return np.concatenate([shadowed(ground, face, math.hypot(cx, cy) - r), face])


def fused(points, config=ON):
    fm = FusedMap(size_m=20.0, resolution_m=0.5, config=config, center_xy_m=(5.0, 0.0))
    fm.update(points, Pose2(0.0, 0.0, 0.0), origin_m=(0.0, 0.0, 0.6))
    return fm, fm.to_multimap()


def disc_cells(grid, cx, cy, r, min_fraction=0.25):
    """Cells at least ``min_fraction`` inside the disc (4×4 sub-samples, as the stamp)."""
    X, Y = grid.cell_centers()
    off = (np.arange(4) + 0.5) / 4 * grid.resolution_m - 0.5 * grid.resolution_m
    inside = np.zeros(grid.shape)
    for u in off:
        for v in off:
            inside += (X + u - cx) ** 2 + (Y + v - cy) ** 2 <= r * r
    return inside / 16.0 >= min_fraction


def test_half_seen_cylinder_gives_its_full_disc():
    pts = cylinder_scene()
    res = process_scan(pts, origin_m=(0.0, 0.0, 0.6))
    cols = find_columns(res, (0.0, 0.0))
    ro = find_round_objects(res, (0.0, 0.0), ON, cols.point_mask)
    assert len(ro.radius_m) == 1
    np.testing.assert_allclose(ro.center_xy_m[0], [6.25, 0.25], atol=0.05)
    assert abs(ro.radius_m[0] - 1.0) < 0.05
    fm, mm = fused(pts)
    lab = np.nan_to_num(mm["cover"]) >= 0.5
    # the far half, which the LiDAR never saw, is cover too: the full disc, nothing outside it
    np.testing.assert_array_equal(lab, disc_cells(fm.grid, *ro.center_xy_m[0], ro.radius_m[0]))
    assert lab[disc_cells(fm.grid, 6.25, 0.25, 1.0, 0.5)].all()
    # without completion only the near face is cover: the cells behind it stay unknown
    _, mm0 = fused(pts, OFF)
    lab0 = np.nan_to_num(mm0["cover"]) >= 0.5
    assert np.count_nonzero(lab0) < 0.7 * np.count_nonzero(lab)
    ij = fm.grid.world_to_cell(np.array([7.0, 0.25]))  # behind the centre, never seen
    assert np.isnan(mm0["cover"][ij[0], ij[1]]) and mm["cover"][ij[0], ij[1]] == 1.0


def wall_scene(corner=False):
    # a 4 m straight wall face 6 m away (a line), or the corner of a 2 m box seen diagonally
    zs = np.arange(0.05, 1.5, 0.05)
    if corner:
        t = np.arange(0.0, 2.0, 0.03)
        s = math.sqrt(0.5)
        xy = np.concatenate([np.column_stack([6.0 + t * s, t * s]), np.column_stack([6.0 + t * s, -t * s])])
    else:
        y = np.arange(-2.0, 2.0, 0.03)
        xy = np.column_stack([6.0 + 0.02 * (np.arange(len(y)) % 3), y])  # range noise: a face with some depth
    face = np.column_stack([np.repeat(xy, len(zs), axis=0), np.tile(zs, len(xy))])
    ground = lattice_ground(-2, 12, -6, 6, 0.1)
    ground = ground[~((ground[:, 0] >= 5.9) & (np.abs(ground[:, 1]) <= 2.2) & (ground[:, 0] <= 9.0))]
    return np.concatenate([shadowed(ground, face, 5.9), face])


@pytest.mark.parametrize("corner", [False, True])
def test_wall_and_box_corner_are_not_completed(corner):
    pts = wall_scene(corner)
    res = process_scan(pts, origin_m=(0.0, 0.0, 0.6))
    assert res.n_cover_objects >= 1
    ro = find_round_objects(res, (0.0, 0.0), ON)
    assert len(ro.radius_m) == 0
    _, mm = fused(pts)
    _, mm0 = fused(pts, OFF)
    np.testing.assert_array_equal(mm["cover"], mm0["cover"])


def test_ray_cast_bush_gives_its_widest_disk():
    # an ellipsoid bush (r 1.2 m, 1.8 m tall) scanned by VLP-32C-like rings from 6 m: the
    # fitted circle is its widest disk, and every cell well inside that disk is cover
    cx, cy, r = 6.0, 0.0, 1.2
    pts = cast(AZ, ellipsoids=[bush(cx, cy, r)])
    fm, res, mm = fuse(pts, ON)
    ro = find_round_objects(res, (0.0, 0.0), ON, find_columns(res, (0.0, 0.0)).point_mask)
    assert len(ro.radius_m) == 1
    np.testing.assert_allclose(ro.center_xy_m[0], [cx, cy], atol=0.08)
    assert abs(ro.radius_m[0] - r) < 0.08
    X, Y = fm.grid.cell_centers()
    lab = np.nan_to_num(mm["cover"]) >= 0.5
    assert lab[np.hypot(X - cx, Y - cy) <= r - 0.25].all()
    assert not lab[np.hypot(X - cx, Y - cy) >= r + 0.4].any()
    # the ground seen under the bulge is counted once (as cover), never twice: a density in [0, 1]
    assert np.nanmax(mm["cover"]) <= 1.0 and fm.stats.n_band_ground.min() >= 0
    _, _, mm0 = fuse(pts, OFF)
    assert np.count_nonzero(np.nan_to_num(mm0["cover"]) >= 0.5) < np.count_nonzero(lab)


def test_no_completion_without_sensor_position_or_when_off():
    pts = cylinder_scene()
    res = process_scan(pts)
    assert len(find_round_objects(res, (0.0, 0.0), OFF).radius_m) == 0
    assert len(find_round_objects(res, (0.0, 0.0), ON).radius_m) == 1


def test_seen_beneath_counts_returns_under_the_disc_middle():
    cx, cy, r = np.array([0.0]), np.array([0.0]), np.array([1.0])
    zmin = np.array([2.0])
    pts = np.array([[0.1, 0.0, 0.0],    # ground under the middle: counted
                    [0.0, -0.4, 1.3],   # 0.7 m below the lowest return: counted
                    [0.8, 0.0, 0.0],    # under the rim, outside the inner half: not counted
                    [0.2, 0.2, 1.5],    # only 0.5 m below: not counted (margin 0.6 m)
                    [5.0, 5.0, 0.0]])   # far away
    np.testing.assert_array_equal(seen_beneath(pts, (cx, cy, r), zmin, 0.5, 0.6), [2])
    assert len(seen_beneath(pts, (cx[:0], cy[:0], r[:0]), zmin[:0], 0.5, 0.6)) == 0


@pytest.mark.parametrize("field,value", [("round_max_radius_m", -1.0), ("round_max_radius_m", float("nan")),
                                         ("round_max_radius_m", "big")])
def test_bad_round_config_names_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        CoverConfig(**{field: value})
