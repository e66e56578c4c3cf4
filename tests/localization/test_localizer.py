import math

import numpy as np
import pytest

from encomp.evaluation.drives import gps_drive, run_gps_drive
from encomp.errors import ConfigError, InputError
from encomp.geometry import Pose2
from encomp.localization import Localizer, LocalizerConfig, ate_rmse


def _straight(loc, n, dx=0.1, t0=0.0):
    for k in range(n):
        loc.add_odometry(t0 + 0.1 * (k + 1), (dx, 0.0, 0.0))


def test_odometry_only_integrates_and_covariance_grows():
    loc = Localizer()
    loc.initialize(0.0, Pose2(1.0, 2.0, math.pi / 2))
    e0 = loc.update()
    _straight(loc, 50)
    e1 = loc.update()
    assert e1.pose.x_m == pytest.approx(1.0, abs=1e-6)
    assert e1.pose.y_m == pytest.approx(7.0, abs=1e-6)
    assert e1.covariance.shape == (3, 3)
    assert np.trace(e1.covariance) > np.trace(e0.covariance)
    assert e1.index == 50 and e1.t_s == pytest.approx(5.0)


def test_gps_pulls_estimate_and_outlier_is_rejected():
    loc = Localizer(LocalizerConfig(gps_sigma_m=0.5))
    loc.initialize(0.0, (0.0, 0.0, 0.0), sigmas=(5.0, 5.0, 0.01))
    for k in range(10):
        loc.add_odometry(0.1 * (k + 1), (0.1, 0.0, 0.0))
        loc.add_gps((3.0 + 0.1 * (k + 1), 0.0))
    e = loc.update()
    assert e.pose.x_m == pytest.approx(4.0, abs=0.3)  # GPS says the robot is 3 m further
    assert e.gps_used == 10
    loc.add_odometry(1.1, (0.1, 0.0, 0.0))
    assert loc.add_gps((104.1, 0.0)) is False          # 100 m off: gated out, documented, no raise
    e2 = loc.update()
    assert e2.gps_rejected == 1
    assert abs(e2.pose.x_m - e.pose.x_m - 0.1) < 0.2


def test_robust_kernel_limits_outlier_pull():
    """An outlier inside the gate (20 m off, the gate 25 m): the Cauchy kernel moves the estimate far
    less than a Gaussian would."""
    shifts = {}
    for kernel in ("cauchy", "none"):
        loc = Localizer(LocalizerConfig(gps_sigma_m=1.0, gps_kernel=kernel))
        loc.initialize(0.0, (0.0, 0.0, 0.0), sigmas=(1.0, 1.0, 0.01))
        for k in range(20):
            loc.add_odometry(0.1 * (k + 1), (0.0, 0.0, 0.0), sigmas=(1e-3, 1e-3, 1e-3))
            loc.add_gps((0.0, 0.0))
        loc.add_odometry(2.1, (0.0, 0.0, 0.0), sigmas=(1e-3, 1e-3, 1e-3))
        loc.add_gps((20.0, 0.0))
        shifts[kernel] = abs(loc.update().pose.x_m)
    assert shifts["cauchy"] < 0.25 * shifts["none"]


def test_ranges_to_beacons_localize():
    beacons = {0: (10.0, 0.0), 1: (0.0, 10.0), 2: (-10.0, -5.0)}
    loc = Localizer(LocalizerConfig(range_sigma_m=0.1), beacons=beacons)
    loc.initialize(0.0, (2.0, -1.0, 0.0), sigmas=(5.0, 5.0, 0.1))  # start 2.2 m off, loose prior
    true = np.array([0.0, 0.0])
    for k in range(5):
        loc.add_odometry(0.1 * (k + 1), (0.0, 0.0, 0.0), sigmas=(1e-3, 1e-3, 1e-3))
        for b, xy in beacons.items():
            loc.add_range(b, float(np.hypot(*(np.array(xy) - true))))
    e = loc.update(iterations=5)
    assert np.hypot(e.pose.x_m, e.pose.y_m) < 0.1


@pytest.mark.parametrize("call,match", [
    (lambda l: l.add_odometry(1.0, (np.nan, 0.0, 0.0)), "finite"),
    (lambda l: l.add_odometry(-1.0, (0.1, 0.0, 0.0)), "t_s must increase"),
    (lambda l: l.add_odometry(0.0, (0.1, 0.0, 0.0)), "t_s must increase"),
    (lambda l: l.add_range(0, 0.0), "range_m"),
    (lambda l: l.add_range(0, -3.0), "range_m"),
    (lambda l: l.add_range(0, float("nan")), "range_m"),
    (lambda l: l.add_range(7, 3.0), "beacon_id"),
    (lambda l: l.add_gps((np.inf, 0.0)), "gps"),
    (lambda l: l.add_relative_pose(0, 5, (1, 0, 0), (0.1, 0.1, 0.1)), "pose index"),
])
def test_bad_input_typed_errors(call, match):
    loc = Localizer(beacons={0: (5.0, 5.0)})
    loc.initialize(0.0, (0.0, 0.0, 0.0))
    with pytest.raises(InputError, match=match):
        call(loc)


def test_uninitialized_and_config_errors():
    with pytest.raises(InputError, match="initialize"):
        Localizer().add_odometry(0.1, (0.1, 0, 0))
    with pytest.raises(ConfigError, match="gps_kernel"):
        LocalizerConfig(gps_kernel="l1")
    with pytest.raises(ConfigError, match="gps_sigma_m"):
        LocalizerConfig(gps_sigma_m=0.0)


def test_relative_pose_factor_corrects_drift():
    """A loop-closure style relative pose pulls a drifted pose back."""
    loc = Localizer()
    loc.initialize(0.0, (0.0, 0.0, 0.0), sigmas=(1e-3, 1e-3, 1e-3))
    for k in range(10):
        loc.add_odometry(0.1 * (k + 1), (0.1, 0.0, 0.0))
    loc.add_relative_pose(0, 10, (0.5, 0.0, 0.0), (1e-3, 1e-3, 1e-3))
    assert loc.update().pose.x_m == pytest.approx(0.5, abs=0.01)


def test_gps_drive_short_and_dropout_degrades_gracefully():
    """A 60 m GPS drive with a 20 s dropout: error grows in the dropout, shrinks after, nothing fails."""
    d = gps_drive(np.random.default_rng(3), length_m=60.0, dropout_s=(25.0, 45.0))
    r = run_gps_drive(d, dropout_s=(25.0, 45.0))
    # over 60 m this odometry (1 % scale, 0.1 deg/s bias) dead-reckons to ~0.55 m, GPS is sigma 2 m:
    # the fused estimate stays within a metre (it need not beat dead reckoning on so short a drive)
    assert r.ate_online_m < 1.0
    t = d.t_s
    sig_in = r.sigma_xy_m[(t > 40) & (t < 45)].mean()
    sig_before = r.sigma_xy_m[(t > 20) & (t < 25)].mean()
    sig_after = r.sigma_xy_m[(t > 55)].mean()
    assert sig_in > 1.5 * sig_before        # covariance reports the dropout
    assert sig_after < sig_in
    assert np.isfinite(r.errors_m).all()


def test_sim_odometry_and_gps_through_localizer():
    """encomp.sim's odometry deltas and GPS fixes feed the localizer directly (short drive)."""
    pytest.importorskip("open3d")
    from encomp.evaluation.drives import sim_gps_drive

    d = sim_gps_drive(0, length_m=40.0)
    r = run_gps_drive(d)
    assert len(d.gps_k) >= 30
    assert np.isfinite(r.errors_m).all()
    assert r.ate_smoothed_m < 1.5
