"""Scan-matching factors in the GPS drive: the courtyard world, GPS masking, relative yaw factors, relinearization."""
import math

import numpy as np
import pytest

from encomp.evaluation.drives import courtyard_scenario, gps_drive, mask_gps, relative_from_truth, run_gps_drive
from encomp.localization import Localizer, LocalizerConfig


def _loop_path(n=600, dt=0.1):
    th = np.cumsum(np.full(n, 0.2 * dt))
    xy = np.cumsum(np.column_stack([np.cos(th), np.sin(th)]) * dt, axis=0)
    return np.vstack([[0.0, 0.0], xy])


def test_courtyard_world_keeps_clear_of_the_route():
    """Every solid object keeps >= clearance from the route (the fixed command sequence never collides)."""
    pytest.importorskip("open3d")
    from encomp.sim.scenario import parse_scenario
    from encomp.sim.world import World

    path = _loop_path()
    sc = parse_scenario(courtyard_scenario(3, path, clearance_m=2.5))
    kinds = {o.kind for o in sc.objects}
    assert "building" in kinds and kinds & {"tree", "box", "bush", "rock"}
    clear = World(sc).clearance(path)
    assert clear.min() >= 2.0          # 2.5 m from centres / box half-diagonals; footprints are inside that
    # the same seed gives the same layout
    assert courtyard_scenario(3, path) == courtyard_scenario(3, path)


def test_mask_gps_drops_only_the_outage():
    d = gps_drive(np.random.default_rng(0), length_m=30.0)
    m = mask_gps(d, ((10.0, 20.0),))
    tk = m.t_s[m.gps_k]
    assert not np.any((tk >= 10.0) & (tk < 20.0))
    assert len(m.gps_k) == len(d.gps_k) - int(np.sum((d.t_s[d.gps_k] >= 10.0) & (d.t_s[d.gps_k] < 20.0)))
    assert np.array_equal(m.odom, d.odom)
    keep = np.isin(d.gps_k, m.gps_k)
    assert np.array_equal(d.gps_xy[keep], m.gps_xy)


def test_relative_yaw_factors_cut_the_heading_error():
    """Yaw-only relative factors every 1 s (ICP-like, 0.03 deg noise) make the gyro bias observable:
    the online heading error drops several-fold against GPS (sigma 2 m) + odometry alone."""
    rng = np.random.default_rng(5)
    d = gps_drive(rng, length_m=80.0, gyro_bias_radps=math.radians(0.5))
    rel = relative_from_truth(d, rng=rng)
    yaw = {}
    for name, r in (("odom_gps", None), ("scan", rel)):
        res = run_gps_drive(d, relative=r)
        err = np.degrees(np.abs(np.angle(np.exp(1j * (res.online[:, 2] - d.truth[:, 2])))))
        yaw[name] = float(np.median(err[200:]))
    assert yaw["scan"] < 0.5 * yaw["odom_gps"]


def test_relative_rows_older_than_the_window_are_skipped():
    """run_gps_drive drops a scan factor whose keyframe was marginalized instead of raising."""
    d = gps_drive(np.random.default_rng(1), length_m=20.0)
    rel = np.array([[0.0, 150.0, 0.0, 0.0, 0.0]])        # 15 s apart, window 3 s
    r = run_gps_drive(d, relative=rel)
    assert np.isfinite(r.online).all()


def test_extra_iterations_relinearize():
    """update(iterations=5) converges from 2.2 m off on range factors (nonlinear)."""
    beacons = {0: (10.0, 0.0), 1: (0.0, 10.0), 2: (-10.0, -5.0)}
    loc = Localizer(LocalizerConfig(range_sigma_m=0.1), beacons=beacons)
    loc.initialize(0.0, (2.0, -1.0, 0.0), sigmas=(5.0, 5.0, 0.1))
    loc.add_odometry(0.1, (0.0, 0.0, 0.0), sigmas=(1e-3, 1e-3, 1e-3))
    for b, xy in beacons.items():
        loc.add_range(b, float(np.hypot(*xy)))
    one = loc.update()
    loc2 = Localizer(LocalizerConfig(range_sigma_m=0.1), beacons=beacons)
    loc2.initialize(0.0, (2.0, -1.0, 0.0), sigmas=(5.0, 5.0, 0.1))
    loc2.add_odometry(0.1, (0.0, 0.0, 0.0), sigmas=(1e-3, 1e-3, 1e-3))
    for b, xy in beacons.items():
        loc2.add_range(b, float(np.hypot(*xy)))
    five = loc2.update(iterations=5)
    assert math.hypot(five.pose.x_m, five.pose.y_m) < 0.05
    assert math.hypot(five.pose.x_m, five.pose.y_m) <= math.hypot(one.pose.x_m, one.pose.y_m) + 1e-9


def test_short_courtyard_drive_scan_matches_like_the_navigator():
    """8 m of the courtyard drive: every 1 s keyframe pair is ICP-matched, relative yaw within 0.2 deg of the truth."""
    pytest.importorskip("open3d")
    from encomp.evaluation.drives import sim_scan_drive

    sd = sim_scan_drive(0, length_m=8.0)
    assert sd.n_attempts == 8 and len(sd.relative) >= 6
    tr = sd.drive.truth
    for i, j, dx, dy, dyaw in sd.relative:
        a, b = tr[int(i)], tr[int(j)]
        assert j - i == 10
        assert abs(math.degrees(math.remainder(dyaw - (b[2] - a[2]), 2 * math.pi))) < 0.2
        c, s = math.cos(a[2]), math.sin(a[2])
        assert math.hypot(dx - (c * (b[0] - a[0]) + s * (b[1] - a[1])), dy - (-s * (b[0] - a[0]) + c * (b[1] - a[1]))) < 0.1
