import numpy as np
import pytest

from encomp.evaluation.drives import closed_loop, reference_paths

PATHS = reference_paths(0.3)  # shorter than the bench's paths, same shapes (fast tests)
from encomp.control import (MpcConfig, MpcController, MpcStatus, ReferencePath, SafetySupervisor, f_omega, f_v,
                            unicycle_step)
from encomp.errors import ConfigError, InputError


@pytest.fixture(scope="module")
def supervisor():
    return SafetySupervisor()


@pytest.mark.parametrize("name", ["straight", "s_curve", "corner"])
def test_tracking_error_nominal_speed(supervisor, name):
    r = closed_loop(PATHS[name], supervisor=supervisor)
    assert r.reached
    assert r.rms_cross_track_m <= 0.15
    assert set(r.sources) == {"mpc"}


def test_threat_one_keeps_speed_under_f_v_and_slows_travel(supervisor):
    free = closed_loop(PATHS["s_curve"], supervisor=supervisor, threat=0.0)
    hot = closed_loop(PATHS["s_curve"], supervisor=supervisor, threat=1.0)
    vlim, wlim = f_v(1.0, 0.0), f_omega(1.0, 0.0)
    assert hot.reached
    assert np.all(hot.limits[:, 0] == pytest.approx(vlim))
    assert np.all(hot.commands[:, 0] <= vlim)                  # applied command, every step
    assert np.all(np.abs(hot.commands[:, 1]) <= wlim)
    assert np.nanmax(hot.raw_v) <= vlim + 1e-4                 # the solver itself respects the parameter
    assert hot.travel_time_s > free.travel_time_s * 1.2


def test_limits_change_from_one_call_to_the_next():
    c = MpcController()
    path = ReferencePath([[0, 0], [20, 0]])
    x = np.zeros(3)
    u = (0.0, 0.0)
    for vmax in (2.0, 0.5, 1.2, 0.3):
        for _ in range(15):
            r = c.solve(x, path, v_max_mps=vmax, omega_max_radps=0.4, current_command=u)
            assert r.ok
            assert np.all(r.controls[:, 0] <= vmax + 1e-4)
            assert np.all(np.abs(r.controls[:, 1]) <= 0.4 + 1e-4)
            u = r.command
            x = unicycle_step(x, *u, 0.1)
    # sudden drop below the current speed: the limit wins over the deceleration bound
    r = c.solve(x, path, v_max_mps=0.2, omega_max_radps=0.4, current_command=(1.2, 0.0))
    assert r.ok and r.command[0] <= 0.2


def test_result_is_typed():
    c = MpcController()
    r = c.solve((0.0, 0.0, 0.0), ReferencePath([[0, 0], [10, 0]]), v_max_mps=1.0, omega_max_radps=1.0)
    N = c.config.horizon_steps
    assert r.status == MpcStatus.OK
    assert r.predicted.shape == (N + 1, 3) and r.controls.shape == (N, 2) and r.reference.shape == (N + 1, 3)
    assert np.isfinite(r.cost) and r.solve_time_ms > 0 and r.solver == "sqpmethod"
    assert r.command[0] > 0


def test_bad_input():
    c = MpcController()
    p = ReferencePath([[0, 0], [10, 0]])
    with pytest.raises(InputError, match="pose"):
        c.solve((np.nan, 0, 0), p, v_max_mps=1.0, omega_max_radps=1.0)
    with pytest.raises(InputError, match="v_max_mps"):
        c.solve((0, 0, 0), p, v_max_mps=-1.0, omega_max_radps=1.0)
    with pytest.raises(InputError, match="waypoints"):
        ReferencePath([[0.0, 0.0]])
    with pytest.raises(InputError, match="distinct"):
        ReferencePath([[1.0, 1.0], [1.0, 1.0]])
    with pytest.raises(InputError, match="non-finite"):
        ReferencePath([[0.0, 0.0], [np.nan, 1.0]])
    assert len(ReferencePath([[0, 0], [1, 0], [1, 0], [2, 0]]).xy) == 3  # duplicates dropped (documented)
    with pytest.raises(ConfigError, match="MpcConfig.qp_solver must be 'osqp' or 'qrqp', got 'nope'"):
        MpcConfig(qp_solver="nope")
    with pytest.raises(ConfigError, match="horizon_steps"):
        MpcConfig(horizon_steps=0)


def test_obstacle_clearance_keeps_robot_off_a_post_beside_the_path(supervisor):
    post = np.array([[5.0, 0.3]])  # 0.3 m beside the path: driving the path would hit it (radius 0.4)
    r = closed_loop(np.array([[0.0, 0.0], [10.0, 0.0]]), supervisor=supervisor, obstacles_xy_m=post)
    assert r.reached
    # replay the commands to get the driven positions
    x = np.array([0.0, 0.0, 0.0])
    dmin = np.inf
    for v, w in r.commands:
        x = unicycle_step(x, v, w, 0.1)
        dmin = min(dmin, float(np.hypot(*(x[:2] - post[0]))))
    assert dmin > 0.4


def test_progress_carries_over_a_rebuilt_path_and_resets_on_a_new_one():
    # a U-turn: near the start, the return leg passes 1 m from the outgoing leg
    wp = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 1.0], [0.0, 1.0]])
    mpc = MpcController(MpcConfig())
    path = ReferencePath(wp)
    mpc.reference(path, np.array([4.0, 0.0, 0.0]), 1.0)
    ref, _ = mpc.reference(path, np.array([10.0, 0.5, np.pi / 2]), 1.0)
    assert ref[0] == pytest.approx([10.0, 0.5, np.pi / 2])
    # the same waypoints as a new object (the supervisor rebuilds it each cycle): the robot
    # at (6, 0.9) is on the return leg, not back on the outgoing one 0.9 m away
    ref, _ = mpc.reference(ReferencePath(wp.copy()), np.array([6.0, 0.9, np.pi]), 1.0)
    assert ref[0, :2] == pytest.approx([6.0, 1.0])
    # a different path starts from its own projection
    ref, _ = mpc.reference(ReferencePath(wp + [0.0, 0.01]), np.array([6.0, 0.9, np.pi]), 1.0)
    assert ref[0, :2] == pytest.approx([6.0, 0.01])
