"""Ground seen under a cover object's overhang (``CoverConfig.overhang_reach_m``), ground and
cover around bushes and under canopies, and the ``top_unseen`` layer.

The clouds come from a small analytic ray caster (VLP-32C elevations, 0.2° azimuth
steps, first returns) so that occlusion is physical: a bush's bulge hides what is
behind it and shows the ground under its rim.
"""
import math

import numpy as np
import pytest

from encomp.errors import ConfigError
from encomp.geometry import Pose2
from encomp.perception import CoverConfig, FusedMap, PerceptionConfig
from encomp.perception.numeric import ScanPoints
from encomp.perception.overhang import UnderCoverRule, ground_under_cover

ELEV_DEG = (-25.0, -15.639, -11.31, -8.843, -7.254, -6.148, -5.333, -4.667, -4.0, -3.667, -3.333, -3.0,
            -2.667, -2.333, -2.0, -1.667, -1.333, -1.0, -0.667, -0.333, 0.0, 0.333, 0.667, 1.0,
            1.333, 1.667, 2.333, 3.333, 4.667, 7.0, 10.333, 15.0)
SENSOR_Z = 0.6


def cast(az_deg, slope_x=0.0, ellipsoids=(), cylinders=(), max_range=60.0):
    """First returns of rays from (0, 0, SENSOR_Z) over the plane z = slope_x·x,
    ellipsoids ``(cx, cy, cz, r_xy, r_z)`` and vertical cylinders ``(cx, cy, r, z0, z1)``."""
    E, A = np.meshgrid(np.radians(ELEV_DEG), np.radians(az_deg), indexing="ij")
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    o = np.array([0.0, 0.0, SENSOR_Z])
    t = np.full(len(d), np.inf)
    den = d[:, 2] - slope_x * d[:, 0]
    with np.errstate(divide="ignore"):
        tp = np.where(np.abs(den) > 1e-12, (slope_x * o[0] - o[2]) / den, np.inf)
    t = np.where(tp > 0, tp, t)
    for cx, cy, cz, rxy, rz in ellipsoids:
        s = np.array([rxy, rxy, rz])
        oo, dd = (o - [cx, cy, cz]) / s, d / s
        a, b, c = (dd * dd).sum(1), 2 * (oo * dd).sum(1), (oo * oo).sum() - 1
        disc = b * b - 4 * a * c
        with np.errstate(invalid="ignore"):
            te = (-b - np.sqrt(disc)) / (2 * a)
        t = np.where((disc > 0) & (te > 0) & (te < t), te, t)
    for cx, cy, r, z0, z1 in cylinders:
        ox, oy = o[0] - cx, o[1] - cy
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        b = 2 * (ox * d[:, 0] + oy * d[:, 1])
        c = ox * ox + oy * oy - r * r
        disc = b * b - 4 * a * c
        with np.errstate(invalid="ignore"):
            tc = (-b - np.sqrt(disc)) / (2 * a)
        z = o[2] + tc * d[:, 2]
        t = np.where((disc > 0) & (tc > 0) & (tc < t) & (z >= z0) & (z <= z1), tc, t)
    keep = t < max_range
    return o + d[keep] * t[keep, None]


def bush(cx, cy, r=1.2, h=1.8):
    """An ellipsoid standing on z = 0, sunk 5 cm like the simulator's bushes."""
    return (cx, cy, 0.5 * (h + 0.05) - 0.05, r, 0.5 * (h + 0.05))


def fuse(points, config=PerceptionConfig(), size_m=30.0):
    fm = FusedMap(size_m=size_m, resolution_m=0.5, config=config, center_xy_m=(0.0, 0.0))
    res = fm.update(points, Pose2(0.0, 0.0, 0.0), origin_m=(0.0, 0.0, SENSOR_Z))
    return fm, res, fm.to_multimap()


AZ = np.arange(-30.0, 30.0, 0.2)


def test_ground_under_a_bush_bulge_is_flagged_inside_its_disk_and_stays_ground():
    cx, cy, r = 6.0, 0.0, 1.2
    pts = cast(AZ, ellipsoids=[bush(cx, cy, r)])
    no_round = CoverConfig(round_max_radius_m=0.0)  # the overhang test alone (completion fills the disk)
    fm, res, mm = fuse(pts, PerceptionConfig(cover=no_round))
    rho = np.hypot(res.points[:, 0] - cx, res.points[:, 1] - cy)
    under = res.under_cover
    assert under.any()
    # the flagged returns lie under the bush (inside its widest disk; a few grazing its
    # rim land just outside) and are ground
    assert np.mean(rho[under] <= r + 0.05) >= 0.95 and np.all(rho[under] <= r + 0.15)
    assert np.all(res.ground.is_ground[under])
    assert np.all(np.abs(res.points[under, 2]) < 0.25)
    # ... and the ground there is still found: the ground layer under the bulge is 0
    # within the ground tolerance (0.2 m: the bush's surface below 0.2 m counts as ground)
    ij = fm.grid.world_to_cell(res.points[under, :2])
    assert np.all(np.abs(mm["ground"][ij[:, 0], ij[:, 1]]) < 0.2)
    assert np.median(np.abs(mm["ground"][ij[:, 0], ij[:, 1]])) < 0.05
    # the flagged ground makes more of the (seen) disk cover than without the test
    X, Y = fm.grid.cell_centers()
    disk = np.hypot(X - cx, Y - cy) <= r - 0.25
    n_on = np.count_nonzero(disk & (np.nan_to_num(mm["cover"]) >= 0.5))
    _, _, mm0 = fuse(pts, PerceptionConfig(cover=CoverConfig(overhang_reach_m=0.0, round_max_radius_m=0.0)))
    n_off = np.count_nonzero(disk & (np.nan_to_num(mm0["cover"]) >= 0.5))
    assert n_on > n_off


def test_ground_in_the_gaps_of_a_bush_ring_is_found_and_open():
    # six bushes on a 5 m circle around the sensor: the ground seen through the gaps
    # and around the bushes is ground (z ~ 0) and not cover
    ring = [bush(5.0 * math.cos(a), 5.0 * math.sin(a)) for a in np.radians(np.arange(0, 360, 60))]
    pts = cast(np.arange(0.0, 360.0, 0.2), ellipsoids=ring)
    fm, res, mm = fuse(pts)
    X, Y = fm.grid.cell_centers()
    d_bush = np.min([np.hypot(X - b[0], Y - b[1]) for b in ring], axis=0)
    open_seen = (d_bush > 1.2 + 0.75) & np.isfinite(mm["ground"])
    assert np.count_nonzero(open_seen & (np.hypot(X, Y) > 6.5)) > 50, "ground beyond the ring, through the gaps"
    assert np.all(np.abs(mm["ground"][open_seen]) < 0.1)
    assert not np.any(np.nan_to_num(mm["cover"][open_seen]) >= 0.5)
    assert np.all(mm["traversable"][open_seen & (d_bush > 2.5)] == 1.0)
    # each bush is cover somewhere on its near side
    lab = np.nan_to_num(mm["cover"]) >= 0.5
    for b in ring:
        assert np.any(lab & (np.hypot(X - b[0], Y - b[1]) <= 1.2))


@pytest.mark.parametrize("slope_deg", [0.0, 10.0])
def test_trunk_and_canopy_over_sloped_ground_only_trunk_cells_are_cover(slope_deg):
    s = math.tan(math.radians(slope_deg))
    tx, ty, tr = 7.25, 0.25, 0.3
    zg = s * tx
    trunk = (tx, ty, tr, zg - 0.05, zg + 5.0)
    canopy = (tx, ty, zg + 4.5, 2.5, 1.5)   # underside 3 m above the ground
    pts = cast(AZ, slope_x=s, ellipsoids=[canopy], cylinders=[trunk])
    fm, res, mm = fuse(pts)
    X, Y = fm.grid.cell_centers()
    lab = np.nan_to_num(mm["cover"]) >= 0.5
    near_trunk = np.hypot(X - tx, Y - ty) <= tr + 0.5 * math.sqrt(2) * 0.5
    assert np.any(lab & near_trunk)
    assert not np.any(lab & ~near_trunk), "canopy cells or the slope are not cover"
    # the ground under the canopy is found on the slope and stays drivable
    under = (np.hypot(X - tx, Y - ty) > 1.0) & (np.hypot(X - tx, Y - ty) < 2.3) & np.isfinite(mm["ground"])
    assert np.count_nonzero(under) > 10
    assert np.all(np.abs(mm["ground"][under] - s * X[under]) < 0.15)
    # drivable except next to the trunk: on the slope the trunk's 1 m ground cell is
    # filled from a neighbour, which leaves a 0.22 m step on its downhill side (a known
    # limitation of the 1 m ground cells)
    assert np.all(mm["traversable"][under & (np.hypot(X - tx, Y - ty) > 1.5)] == 1.0)


def _guc(pts, is_ground, is_cover, band, oz):
    return ground_under_cover(ScanPoints(pts, band, band, is_ground, is_cover), (0.0, 0.0, oz),
                              UnderCoverRule(2.0, math.radians(0.2), 0.8, 0.1, 30.0))


def test_ground_under_cover_kernel_by_hand():
    # one firing column along +x from a sensor at (0, 0, 0.6); cover points at r = 5 m
    # from z = 0.5 to 1.5; ray heights at r = 5 toward ground at r = 5.5 / 7: 0.055 / 0.17
    c = np.array([[5.0, 0.0, z] for z in (0.5, 1.0, 1.5)])
    g = np.array([[4.0, 0.0, 0.0], [5.5, 0.0, 0.0], [5.05, 0.0, 0.0], [7.0, 0.0, 0.0]])
    pts = np.vstack([c, g])
    is_ground = np.array([False] * 3 + [True] * 4)
    is_cover = np.array([True] * 3 + [False] * 4)
    band = np.where(is_cover, pts[:, 2], 0.0)
    out = _guc(pts, is_ground, is_cover, band, 0.6)
    # in front: not under; 0.5 m behind, under the object: yes; 5 cm behind (a wall's
    # foot): no; 2 m behind (beyond the reach): no
    assert out.tolist() == [False, False, False, False, True, False, False]
    # the same ground point in another column (1° away) is not under it
    g2 = np.array([[5.5 * math.cos(math.radians(1.0)), 5.5 * math.sin(math.radians(1.0)), 0.0]])
    out2 = _guc(np.vstack([c, g2]), np.array([False] * 3 + [True]), np.array([True] * 3 + [False]),
                np.array([0.5, 1.0, 1.5, 0.0]), 0.6)
    assert not out2.any()
    # a sensor 2 m up: the ray to (5.5, 0, 0) is 0.18 m high at r = 5, under the object;
    # a cover point of the span below the ray (a solid down to the ground): not under
    out3 = _guc(pts, is_ground, is_cover, band, 2.0)
    assert out3[4]
    low = np.vstack([pts, [[5.0, 0.0, 0.02]]])
    out4 = _guc(low, np.append(is_ground, False), np.append(is_cover, True), np.append(band, 0.02), 2.0)
    assert not out4[4]


@pytest.mark.parametrize("value", [-1.0, float("nan"), "far"])
def test_bad_overhang_reach_is_a_config_error(value):
    with pytest.raises(ConfigError, match="overhang_reach_m"):
        CoverConfig(overhang_reach_m=value)


def test_top_unseen_marks_heights_that_are_lower_bounds():
    # a 1.8 m bush seen from a 0.6 m sensor: its highest returns came from rising rays,
    # so the bush cells' height is a lower bound (1); open ground is seen from above (0)
    from encomp.grid import GridSpec
    from encomp.perception import maps_from_points

    pts = cast(AZ, ellipsoids=[bush(6.0, 0.0)])
    fm, res, mm = fuse(pts)
    X, Y = fm.grid.cell_centers()
    t = mm["top_unseen"]
    seen = np.isfinite(mm["height"])
    assert np.array_equal(np.isfinite(t), seen)
    hi = seen & (mm["height"] > SENSOR_Z + 1e-9)
    np.testing.assert_array_equal(t[seen], hi[seen].astype(float))
    assert np.any(t[np.hypot(X - 6.0, Y) <= 1.2] == 1.0)
    assert np.all(t[seen & (np.hypot(X - 6.0, Y) > 2.0)] == 0.0)
    # without a sensor position the mark is unknown
    g = GridSpec(-5.0, -10.0, 0.5, (40, 40))
    assert np.all(np.isnan(maps_from_points(pts, g)["top_unseen"]))
