"""map_replay: the Navigator's fused map at its own poses against the map at the true poses."""
import numpy as np
import pytest

from encomp.errors import InputError
from encomp.evaluation.log import RunLog
from encomp.evaluation.map_replay import replay_map
from encomp.sim import load_scenario


def _drive(scn, yaw_err_deg=0.0):
    t = np.arange(0, 2.01, 0.1)
    s = scn.start
    pose = np.column_stack([s.x_m + t, np.full_like(t, s.y_m), np.full_like(t, s.yaw_rad)])
    est = pose.copy()
    est[:, 2] += np.radians(yaw_err_deg) * np.sin(7 * t)  # a yaw error that swings between scans
    return RunLog({"scenario": scn.name}, {"t_s": t, "pose": pose, "est_pose": est})


def test_estimate_equal_to_truth_gives_the_truth_map_and_a_yaw_error_blocks_free_cells():
    scn = load_scenario("urban")
    exact = _drive(scn)
    a = replay_map(exact, scn, poses="truth", every=10)
    b = replay_map(exact, scn, poses="estimate", every=10)
    assert a == b and a["n_scans"] == 3
    c = replay_map(_drive(scn, yaw_err_deg=4.0), scn, poses="estimate", every=10)
    assert c["blocked_free"] > a["blocked_free"] and c["cover_iou"] < a["cover_iou"]


def test_bad_arguments():
    scn = load_scenario("urban")
    log = _drive(scn)
    with pytest.raises(InputError, match="poses"):
        replay_map(log, scn, poses="odometry")
    with pytest.raises(InputError, match="every"):
        replay_map(log, scn, every=0)
    nan = RunLog({}, {**log.arrays, "est_pose": np.full_like(log["est_pose"], np.nan)})
    with pytest.raises(InputError, match="no estimated poses"):
        replay_map(nan, scn, poses="estimate")
