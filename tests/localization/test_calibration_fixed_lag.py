"""Odometry calibration states, the fixed-lag window, restarts, GPS recovery after a gap."""
import math

import numpy as np
import pytest

from encomp.errors import ConfigError, InputError
from encomp.localization import Localizer, LocalizerConfig


def _circle_drive(loc, n, *, scale=1.0, bias_radps=0.0, gps_sigma=0.05, rng=None, v=1.0, dt=0.1,
                  gps_every=10, t0=0.0, x0=(0.0, 0.0, 0.0)):
    """Weave (v, w = 0.1 + 0.2 sin(t/5)); odometry reads distance x scale and turn + bias; GPS of the truth.

    The turn rate varies so a yaw-rate scale and a yaw-rate bias are distinguishable.
    """
    rng = rng or np.random.default_rng(0)
    x, y, th = x0
    for k in range(n):
        w = 0.1 + 0.2 * math.sin((t0 + dt * k) / 5.0)
        # exact arc
        dth = w * dt
        r = v / w
        dx_b, dy_b = r * math.sin(dth), r * (1 - math.cos(dth))
        x += math.cos(th) * dx_b - math.sin(th) * dy_b
        y += math.sin(th) * dx_b + math.cos(th) * dy_b
        th += dth
        loc.add_odometry(t0 + dt * (k + 1), (dx_b * scale, dy_b * scale, dth + bias_radps * dt))
        if (k + 1) % gps_every == 0 and gps_sigma is not None:
            loc.add_gps(np.array([x, y]) + rng.normal(0, gps_sigma, 2), sigma_m=max(gps_sigma, 1e-3))
        est = loc.update()
    return est, np.array([x, y, th])


def test_calibration_states_recover_scale_and_gyro_bias():
    """5 % long odometry and 0.01 rad/s gyro bias on a circle with precise GPS: both are estimated."""
    loc = Localizer(LocalizerConfig(gps_sigma_m=0.05))
    loc.initialize(0.0, (0.0, 0.0, 0.0), sigmas=(0.05, 0.05, 0.01))
    est, truth = _circle_drive(loc, 600, scale=1.05, bias_radps=0.01)
    cal = loc.calibration()
    assert cal.distance_scale == pytest.approx(1 / 1.05, abs=0.005)   # true distance / odometry distance
    assert cal.yaw_bias_radps == pytest.approx(0.01, abs=0.001)
    assert cal.yaw_scale == pytest.approx(1.0, abs=0.01)
    assert math.hypot(est.pose.x_m - truth[0], est.pose.y_m - truth[1]) < 0.1


def test_learned_calibration_carries_dead_reckoning_through_gps_gap():
    """After learning the bias, 30 s without GPS drifts far less than with calibration off."""
    errs = {}
    for on in (True, False):
        loc = Localizer(LocalizerConfig(gps_sigma_m=0.05, estimate_odom_calibration=on))
        loc.initialize(0.0, (0.0, 0.0, 0.0), sigmas=(0.05, 0.05, 0.01))
        est, tr = _circle_drive(loc, 600, scale=1.05, bias_radps=0.01)
        est, tr = _circle_drive(loc, 300, scale=1.05, bias_radps=0.01, gps_sigma=None, t0=60.0, x0=tuple(tr))
        errs[on] = math.hypot(est.pose.x_m - tr[0], est.pose.y_m - tr[1])
    assert errs[True] < 0.5
    assert errs[True] < 0.25 * errs[False]


def test_fixed_lag_window_bounds_the_graph_and_keeps_the_trajectory():
    loc = Localizer(LocalizerConfig(smoother_lag_s=2.0))
    loc.initialize(0.0, (0.0, 0.0, 0.0))
    _circle_drive(loc, 300, gps_sigma=0.5)
    n300 = loc._smoother.getFactors().nrFactors()  # non-null factors (iSAM2 keeps removed slots empty)
    _circle_drive(loc, 700, gps_sigma=0.5, t0=30.0)
    n1000 = loc._smoother.getFactors().nrFactors()
    assert loc.first_live_index > 900          # 2 s window at 10 Hz: ~20 live poses
    assert n1000 < 1.5 * n300 + 20              # the factor graph does not grow with the log
    t, poses = loc.trajectory()
    assert poses.shape == (1001, 3) and np.isfinite(poses).all()
    assert np.all(np.diff(t) > 0)
    with pytest.raises(InputError, match="smoother window"):
        loc.add_relative_pose(5, loc.index, (0.0, 0.0, 0.0), (0.1, 0.1, 0.1))


def test_infinite_lag_keeps_every_pose_live():
    loc = Localizer(LocalizerConfig(smoother_lag_s=math.inf))
    loc.initialize(0.0, (0.0, 0.0, 0.0))
    _circle_drive(loc, 50, gps_sigma=0.5)
    assert loc.first_live_index == 0
    loc.add_relative_pose(0, 50, (0.0, 0.0, 0.0), (10.0, 10.0, 10.0))  # still allowed
    assert np.isfinite(loc.update().pose.as_array()).all()


def test_gps_after_a_long_gap_is_accepted_and_pulls_the_estimate_back():
    """60 s without GPS, odometry 2 % long (1.2 m of drift, odometry sigma 5 cm/step: predicted
    sigma_x = 0.05 * sqrt(600) = 1.2 m): the first fixes are 2.4 GPS sigmas from the prediction
    but are neither gated out nor down-weighted by the Huber kernel (its width grows with the
    predicted covariance), so, as a Kalman update would (gain 1.44 / (1.44 + 0.25) = 0.85 for
    the first fix), five fixes bring the estimate within 0.3 m."""
    loc = Localizer(LocalizerConfig(estimate_odom_calibration=False, gps_sigma_m=0.5, odom_sigmas=(0.05, 0.05, 1e-4)))
    loc.initialize(0.0, (0.0, 0.0, 0.0), sigmas=(0.1, 0.1, 1e-4))
    for k in range(100):  # 10 s straight with GPS
        loc.add_odometry(0.1 * (k + 1), (0.1, 0.0, 0.0))
        if (k + 1) % 10 == 0:
            loc.add_gps((0.1 * (k + 1), 0.0))
        loc.update()
    for k in range(100, 700):  # 60 s, odometry reads 2 % long, no GPS
        loc.add_odometry(0.1 * (k + 1), (0.102, 0.0, 0.0))
        e = loc.update()
    assert e.pose.x_m - 70.0 == pytest.approx(1.2, abs=0.05)   # 60 m x 2 % of drift
    assert math.sqrt(e.covariance[0, 0]) == pytest.approx(1.2, rel=0.1)
    used0 = e.gps_used
    for k in range(700, 750):
        loc.add_odometry(0.1 * (k + 1), (0.1, 0.0, 0.0))
        if (k + 1) % 10 == 0:
            assert loc.add_gps((0.1 * (k + 1), 0.0))
        e = loc.update()
    assert e.gps_used == used0 + 5 and e.gps_rejected == 0
    assert abs(e.pose.x_m - 75.0) < 0.3


def test_gps_100m_off_is_rejected_while_uncertain_too():
    loc = Localizer()
    loc.initialize(0.0, (0.0, 0.0, 0.0))
    for k in range(300):  # 30 s without GPS: sigma grows to a few metres, the gate with it
        loc.add_odometry(0.1 * (k + 1), (0.1, 0.0, 0.0))
        loc.update()
    assert loc.add_gps((130.0, 0.0)) is False
    assert loc.update().gps_rejected == 1


class _FailOnce:
    """Stands in for the GTSAM smoother: the next update raises like an indeterminate system."""

    def __init__(self, real):
        self.real, self.calls = real, 0

    def update(self, *a, **kw):
        self.calls += 1
        raise RuntimeError("Indeterminate linear system detected (forced by the test)")

    def __getattr__(self, name):
        return getattr(self.real, name)


@pytest.mark.parametrize("calibrate", [True, False])
def test_failed_smoother_update_restarts_instead_of_raising(calibrate):
    loc = Localizer(LocalizerConfig(estimate_odom_calibration=calibrate, estimate_range_bias=True),
                    beacons={0: (20.0, 0.0)})
    loc.initialize(0.0, (0.0, 0.0, 0.0))
    _circle_drive(loc, 50, gps_sigma=0.2)
    loc.add_range(0, 20.0)
    before = loc.update().pose
    fake = _FailOnce(loc._smoother)
    loc._smoother = fake
    loc.add_odometry(5.1, (0.1, 0.0, 0.02))
    e = loc.update()
    assert fake.calls == 1 and e.n_resets == 1 and loc._smoother is not fake
    assert math.hypot(e.pose.x_m - before.x_m, e.pose.y_m - before.y_m) < 0.3  # one 0.1 m step on
    est, _ = _circle_drive(loc, 30, gps_sigma=0.2, t0=5.1)   # and it keeps going
    loc.add_range(0, 20.0)                                   # the beacon comes back into the new smoother
    est = loc.update()
    assert np.isfinite(est.pose.as_array()).all() and np.isfinite(est.covariance).all()
    t, poses = loc.trajectory()
    assert poses.shape == (82, 3) and np.isfinite(poses).all()


@pytest.mark.parametrize("kw,match", [
    (dict(smoother_lag_s=0.0), "smoother_lag_s"),
    (dict(smoother_lag_s=float("nan")), "smoother_lag_s"),
    (dict(calibration_prior_sigmas=(0.03, -0.01, 0.01)), "calibration_prior_sigmas"),
    (dict(calibration_walk_sigmas=(0.0, 0.0)), "calibration_walk_sigmas"),
])
def test_new_config_fields_validated(kw, match):
    with pytest.raises(ConfigError, match=match):
        LocalizerConfig(**kw)
