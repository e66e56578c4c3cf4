"""PoseTracker: the navigation pose follows odometry at high frequency and the localizer slowly."""
import numpy as np
import pytest

from encomp.errors import ConfigError
from encomp.geometry import Pose2
from encomp.localization import PoseTracker, PoseTrackerConfig
from encomp.types import GpsFix, Observation, OdomReading

NO_GPS = GpsFix(False, np.full(2, np.nan), float("nan"))


def drive(tracker, n, gps_offset_y_m=0.0, v_mps=1.0, dt_s=0.1, t0_s=0.0):
    """Straight along +x from the origin (standing at x = 1.1 m when ``v_mps`` is 0); GPS at 1 Hz,
    offset sideways by ``gps_offset_y_m``."""
    out = []
    for k in range(n):
        t = t0_s + dt_s * k
        x = v_mps * t if v_mps > 0 else 1.1
        odom = OdomReading(v_mps, 0.0, Pose2(x, 0.0, 0.0), Pose2(v_mps * dt_s if t > 0 else 0.0, 0.0, 0.0))
        gps = GpsFix(True, np.array([x, gps_offset_y_m]), 2.0) if k % 10 == 0 else NO_GPS
        tracker.update(Observation(round(t, 9), odom, gps, None, np.zeros((0, 2))))
        out.append((tracker.pose, tracker.estimate))
    return out


def test_without_smoothing_the_navigation_pose_is_the_localizers():
    tr = PoseTracker(PoseTrackerConfig(nav_pose_tau_s=(0.0, 0.0)))
    tr.reset(Pose2(0.0, 0.0, 0.0), 0.1)
    for pose, est in drive(tr, 30, gps_offset_y_m=2.0):
        assert pose == est


def test_a_gps_jump_moves_the_navigation_pose_slowly_and_it_converges():
    tr = PoseTracker(PoseTrackerConfig(nav_pose_tau_s=(10.0, 20.0)))
    tr.reset(Pose2(0.0, 0.0, 0.0), 0.1)
    moving = drive(tr, 12)  # 1.1 s along +x, fixes on the track
    assert moving[-1][0].x_m == pytest.approx(1.1, abs=0.05)  # odometry carries the pose along
    # standing still while the fixes say 2 m to the side: the localizer follows them, the
    # navigation pose only by dt/tau per step, and after many time constants it is there too
    jump = drive(tr, 12, gps_offset_y_m=2.0, v_mps=0.0, t0_s=1.2)
    (pose0, est0), (pose, est) = moving[-1], jump[-1]
    assert est.y_m - est0.y_m > 0.05
    assert 0.0 < pose.y_m - pose0.y_m < 0.2 * (est.y_m - est0.y_m)
    late = drive(tr, 3000, gps_offset_y_m=2.0, v_mps=0.0, t0_s=2.4)  # 300 s more
    pose, est = late[-1]
    assert abs(pose.y_m - est.y_m) < 0.02 and abs(pose.x_m - est.x_m) < 0.02


def test_config_rejects_bad_values_by_name():
    with pytest.raises(ConfigError, match="nav_pose_tau_s"):
        PoseTrackerConfig(nav_pose_tau_s=(-1.0, 2.0))
    with pytest.raises(ConfigError, match="scan_match_sigmas"):
        PoseTrackerConfig(scan_match_sigmas=(0.02, 0.0, 0.001))
    with pytest.raises(ConfigError, match="scan_match_period_s"):
        PoseTrackerConfig(scan_match_period_s=-1.0)
