"""Smoother restarts keep the covariance bounded; the full-batch smoother of loc-eval; the sim-matched config."""
import math

import numpy as np
import pytest

from encomp.errors import ConfigError, InputError
from encomp.evaluation.drives import Drive, run_gps_drive
from encomp.evaluation.loc_eval import sim_matched_config
from encomp.localization import Localizer, LocalizerConfig, ate_rmse, batch_smooth


def test_restart_after_restart_does_not_compound_the_inflation():
    # each restart inflates the last regular covariance (2 sigma); 40 restarts in a row used
    # to double it 40 times (0.5 m * 2**40); now it stays 2 x the last good sigma plus odometry growth.
    # A relative-pose factor as stiff as 0.1 mm / 0.01 mrad makes GTSAM's fixed-lag update fail
    # (indeterminate system) every time: each update restarts the smoother
    loc = Localizer(LocalizerConfig())
    loc.initialize(0.0, (0.0, 0.0, 0.0), sigmas=(0.5, 0.5, 0.05))
    for k in range(10):
        loc.add_odometry(0.1 * (k + 1), (0.1, 0.0, 0.0))
        good = loc.update()
    assert good.n_resets == 0
    sigma_good = good.sigma_xy_m
    assert 0.5 <= sigma_good < 0.6
    for k in range(10, 50):
        i = loc.add_odometry(0.1 * (k + 1), (0.1, 0.0, 0.0))
        loc.add_relative_pose(i - 1, i, (0.1, 0.0, 0.0), (1e-4, 1e-4, 1e-5))
        est = loc.update()
    assert est.n_resets == 40
    assert math.isfinite(est.sigma_xy_m)
    assert est.sigma_xy_m < 2.0 * sigma_good + 0.5
    assert abs(est.pose.x_m - 5.0) < 1e-6   # dead reckoning goes on through the restarts


def _straight_drive(n=300, dt=0.1, v=1.0, scale=1.0, gps_noise=0.0, rng=None):
    t = dt * np.arange(n + 1)
    truth = np.column_stack([v * t, np.zeros(n + 1), np.zeros(n + 1)])
    odom = np.tile([v * dt * scale, 0.0, 0.0], (n, 1))
    ks = np.arange(10, n + 1, 10)
    xy = truth[ks, :2] + (0.0 if rng is None else rng.normal(0.0, gps_noise, (len(ks), 2)))
    return Drive(t, truth, odom, ks, xy)


def _smooth(d, config=None, **kw):
    return batch_smooth(d.t_s, d.odom, d.gps_k, d.gps_xy, d.truth[0], config, prior_sigmas=(0.5, 0.5, 0.05), **kw)


def test_batch_smooth_of_exact_data_is_the_truth():
    d = _straight_drive()
    est = _smooth(d)
    np.testing.assert_allclose(est, d.truth, atol=1e-6)
    # relative-pose factors equal to the true motion leave it there
    rel = np.array([[k, k + 10, 1.0, 0.0, 0.0] for k in range(0, 290, 10)], float)
    np.testing.assert_allclose(_smooth(d, relative=rel, relative_sigmas=(0.02, 0.02, 0.001)), d.truth, atol=1e-6)


def test_batch_smooth_rejects_bad_input():
    d = _straight_drive(n=20)
    with pytest.raises(InputError, match=r"odometry must have shape \(20, 3\)"):
        batch_smooth(d.t_s, d.odom[:-1], d.gps_k, d.gps_xy, d.truth[0])
    with pytest.raises(InputError, match="t_s must be"):
        batch_smooth(d.t_s[::-1], d.odom, d.gps_k, d.gps_xy, d.truth[0])
    with pytest.raises(InputError, match=r"gps_index must be \(G,\) ints in \[0, 20\]"):
        batch_smooth(d.t_s, d.odom, d.gps_k + 20, d.gps_xy, d.truth[0])
    with pytest.raises(InputError, match="relative needs relative_sigmas"):
        batch_smooth(d.t_s, d.odom, d.gps_k, d.gps_xy, d.truth[0], relative=[[0, 10, 1.0, 0.0, 0.0]])
    with pytest.raises(ConfigError, match="config must be a LocalizerConfig"):
        batch_smooth(d.t_s, d.odom, d.gps_k, d.gps_xy, d.truth[0], "fast")


def test_batch_smooth_learns_a_distance_scale_from_exact_gps():
    # odometry reads 5 % long; exact fixes every metre: the batch estimate follows the truth
    d = _straight_drive(scale=1.05)
    est = _smooth(d, LocalizerConfig(calibration_prior_sigmas=(0.1, 0.03, 0.01)))
    # the scale prior (sigma 0.1) shrinks the estimate a little: the GPS information on the scale is about
    # sum(s_i^2) / sigma_gps^2 = 2400 against 1 / 0.1^2 = 100, so about 4 % of the 5 % error remains
    # (0.07 m at 31.5 m of odometry)
    assert np.max(np.abs(est[:, 0] - d.truth[:, 0])) < 0.1
    dr = np.cumsum(np.r_[0.0, d.odom[:, 0]])
    assert abs(dr[-1] - d.truth[-1, 0]) > 1.4     # dead reckoning is 1.5 m off at the end


def test_batch_beats_online_on_noisy_gps():
    d = _straight_drive(gps_noise=2.0, rng=np.random.default_rng(3))
    r = run_gps_drive(d)
    est = _smooth(d, initial=r.online)
    assert ate_rmse(est, d.truth).rmse_m < r.ate_online_m


def test_sim_matched_config_follows_the_simulator_sensors():
    from encomp.sim.simulator import SensorConfig

    s = SensorConfig()
    c = sim_matched_config()
    assert math.isclose(c.odom_sigmas[0], s.odom_v_sigma_mps * 0.1)
    assert math.isclose(c.odom_sigmas[2], s.odom_omega_sigma_radps * 0.1)
    assert c.calibration_prior_sigmas == (s.odom_scale_sigma, s.odom_scale_sigma, s.odom_bias_sigma_radps)
    assert c.gps_sigma_m == s.gps_sigma_m and c.gps_kernel == "none"


def test_relative_errors_of_true_rows_are_zero_and_offsets_show():
    from encomp.evaluation.drives import relative_errors, relative_from_truth

    t = 0.1 * np.arange(41)
    truth = np.column_stack([np.cos(t), np.sin(t), t + math.pi / 2])   # a circle, heading wraps past pi
    d = Drive(t, truth, np.zeros((40, 3)), np.zeros(0, dtype=int), np.zeros((0, 2)))
    rows = relative_from_truth(d, every_steps=10)
    np.testing.assert_allclose(relative_errors(d, rows), 0.0, atol=1e-12)
    rows[:, 2] += 0.1
    rows[:, 4] += 2 * math.pi + 0.01
    err = relative_errors(d, rows)
    np.testing.assert_allclose(err, np.tile([0.1, 0.0, 0.01], (len(rows), 1)), atol=1e-12)
