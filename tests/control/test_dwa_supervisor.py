import numpy as np
import pytest

from encomp.control import (DwaStatus, MpcResult, MpcStatus, ReferencePath, SafetySupervisor, dwa_command,
                            prediction_collides)
from encomp.errors import InputError


def test_dwa_goes_to_goal_and_respects_window():
    r = dwa_command((0, 0, 0), (0.5, 0.0), (5.0, 0.0), np.zeros((0, 2)), v_max_mps=2.0, omega_max_radps=1.5)
    assert r.status == DwaStatus.OK
    assert r.command[0] == pytest.approx(0.6)  # v0 + a·dt: fastest in the window
    assert abs(r.command[1]) < 1e-9
    r = dwa_command((0, 0, 0), (0.0, 0.0), (0.0, 5.0), None, v_max_mps=2.0, omega_max_radps=1.5)
    assert r.command[1] > 0  # turns left toward a goal on the left
    assert r.command[1] <= 0.3 + 1e-9  # alpha_max · dt


def test_dwa_slows_when_no_arc_is_clear():
    obs = np.array([[1.5, y] for y in np.linspace(-0.3, 0.3, 7)])
    r = dwa_command((0, 0, 0), (1.0, 0.0), (6.0, 0.0), obs, v_max_mps=2.0, omega_max_radps=1.5)
    assert r.status == DwaStatus.OK
    assert r.command[0] == pytest.approx(0.9)  # hardest braking in the window


def test_dwa_avoids_obstacle_ahead():
    # a wall 1 m ahead: at 0.5 m/s the 1.5 s straight arc runs 0.75 m, within the 0.4 m radius of it
    obs = np.array([[1.0, y] for y in np.linspace(-0.3, 0.3, 7)])
    r = dwa_command((0, 0, 0), (0.5, 0.0), (6.0, 0.0), obs, v_max_mps=2.0, omega_max_radps=1.5)
    assert r.status == DwaStatus.OK
    assert r.min_clearance_m > 0.4  # the chosen arc stays clear over the horizon
    # keeping the current speed straight ahead would hit it: DWA steers or slows
    assert abs(r.command[1]) > 0 or r.command[0] < 0.5


def test_dwa_boxed_in_brakes():
    ang = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    ring = 0.3 * np.column_stack([np.cos(ang), np.sin(ang)])
    r = dwa_command((0, 0, 0), (1.0, 0.0), (5.0, 0.0), ring, v_max_mps=2.0, omega_max_radps=1.5)
    assert r.status == DwaStatus.NO_ADMISSIBLE and r.n_admissible == 0
    assert r.command == (pytest.approx(0.9), 0.0)


def test_dwa_bad_input():
    with pytest.raises(InputError, match="pose"):
        dwa_command((np.nan, 0, 0), (0, 0), (1, 0), None, v_max_mps=1.0, omega_max_radps=1.0)
    with pytest.raises(InputError, match="v_max_mps"):
        dwa_command((0, 0, 0), (0, 0), (1, 0), None, v_max_mps=-1.0, omega_max_radps=1.0)


class _FakeMpc:
    """Stands in for MpcController to force each takeover case."""

    def __init__(self, mode):
        self.mode = mode

    def reset(self):
        pass

    def solve(self, x0, path, **kw):
        if self.mode == "raise":
            raise RuntimeError("solver exploded")
        N = 20
        pred = np.column_stack([x0[0] + 0.1 * np.arange(N + 1), np.full(N + 1, x0[1]), np.zeros(N + 1)])
        status = {"infeasible": MpcStatus.INFEASIBLE, "failed": MpcStatus.FAILED}.get(self.mode, MpcStatus.OK)
        return MpcResult(status, (1.0, 0.0), pred, np.tile([1.0, 0.0], (N, 1)), pred, 1.0, 0.1, 3, "fake",
                         kw["v_max_mps"], kw["omega_max_radps"])


@pytest.mark.parametrize("mode,reason", [("raise", "mpc_error"), ("infeasible", "mpc_infeasible"),
                                         ("failed", "mpc_failed"), ("collide", "mpc_collision")])
def test_supervisor_dwa_takeover(mode, reason):
    sup = SafetySupervisor(mpc=_FakeMpc(mode))
    obs = np.array([[1.0, 0.0]]) if mode == "collide" else np.array([[1.0, 5.0]])
    d = sup.step((0, 0, 0), [[0, 0], [10, 0]], current_command=(0.5, 0.0), obstacles_xy_m=obs)
    assert d.source == "dwa"
    assert d.reason.startswith(reason)
    assert d.dwa is not None
    assert sup.n_takeovers[reason] == 1


def test_supervisor_uses_mpc_when_fine():
    sup = SafetySupervisor(mpc=_FakeMpc("ok"))
    d = sup.step((0, 0, 0), [[0, 0], [10, 0]], obstacles_xy_m=np.array([[1.0, 5.0]]))
    assert d.source == "mpc" and d.reason == "" and d.command == (1.0, 0.0)


def test_supervisor_real_mpc_collision_case():
    """An obstacle on the path: the real MPC's prediction would collide, so DWA drives."""
    sup = SafetySupervisor()
    obs = np.array([[1.2, 0.0]])
    d = sup.step((0, 0, 0), [[0, 0], [10, 0]], current_command=(1.0, 0.0), obstacles_xy_m=obs)
    if d.source == "mpc":  # MPC steered clear on its own: then its prediction must not collide
        assert not prediction_collides(d.mpc.predicted, obs, sup.config.robot_radius_m)
    else:
        assert d.reason.startswith("mpc_collision")


@pytest.mark.parametrize("pose,path,cmd", [((np.nan, 0, 0), [[0, 0], [1, 0]], (0, 0)),
                                           ((0, 0, 0), [[0, 0]], (0, 0)),
                                           ((0, 0, 0), [[1, 1], [1, 1]], (0, 0)),
                                           ((0, 0, 0), [[0, 0], [1, 0]], (np.nan, 0))])
def test_supervisor_never_raises_on_bad_input(pose, path, cmd):
    sup = SafetySupervisor(mpc=_FakeMpc("ok"))
    d = sup.step(pose, path, current_command=cmd)
    assert d.source == "stop" and d.reason.startswith("invalid_input")
    assert d.command[1] == 0.0


def test_supervisor_nan_threat_is_worst_case():
    sup = SafetySupervisor(mpc=_FakeMpc("ok"))
    d = sup.step((0, 0, 0), [[0, 0], [10, 0]], threat=float("nan"))
    assert d.v_max_mps == pytest.approx(0.7)
