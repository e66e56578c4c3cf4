import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from encomp.control import VelocityLimitConfig, f_omega, f_v, obstacle_density, obstacle_points, threat_level
from encomp.control.limits import OMEGA_FLOOR_RADPS, V_FLOOR_MPS
from encomp.errors import ConfigError, GridError, InputError
from encomp.geometry import Pose2
from encomp.grid import GridSpec

unit = st.floats(0.0, 1.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(unit, unit, unit, unit)
def test_f_v_f_omega_monotone_non_increasing(t1, t2, d1, d2):
    lo_t, hi_t = sorted((t1, t2))
    lo_d, hi_d = sorted((d1, d2))
    for f in (f_v, f_omega):
        assert f(hi_t, lo_d) <= f(lo_t, lo_d) + 1e-12
        assert f(lo_t, hi_d) <= f(lo_t, lo_d) + 1e-12
        assert f(hi_t, hi_d) <= f(lo_t, lo_d) + 1e-12


@settings(max_examples=100, deadline=None)
@given(unit, unit)
def test_limits_within_robot_box(t, d):
    c = VelocityLimitConfig()
    assert V_FLOOR_MPS <= f_v(t, d) <= c.v_robot_max_mps
    assert OMEGA_FLOOR_RADPS <= f_omega(t, d) <= c.omega_robot_max_radps


def test_documented_values():
    assert f_v(0.0, 0.0) == pytest.approx(2.0)
    assert f_v(0.1, 0.0) == pytest.approx(2.0)  # minimal threat: full range
    assert f_v(1.0, 0.0) == pytest.approx(0.7)
    assert f_omega(1.0, 0.0) == pytest.approx(0.75)
    assert f_v(0.0, 0.3) == pytest.approx(1.0)
    assert f_v(0.0, 1.0) == pytest.approx(1.0)
    np.testing.assert_allclose(f_v(np.array([0.0, 1.0]), np.array([0.0, 0.0])), [2.0, 0.7])


@pytest.mark.parametrize("t,d", [(float("nan"), 0.0), (0.0, float("nan")), (-0.1, 0.0), (0.0, 1.5)])
def test_f_v_bad_input(t, d):
    with pytest.raises(InputError, match="threat|density"):
        f_v(t, d)


def test_config_rejects_bad_values():
    with pytest.raises(ConfigError, match="v_robot_max_mps"):
        VelocityLimitConfig(v_robot_max_mps=-1.0)
    with pytest.raises(ConfigError, match="v_robot_max_mps must be >= the floor 0.2 m/s, got 0.1"):
        VelocityLimitConfig(v_robot_max_mps=0.1)
    with pytest.raises(ConfigError, match="omega_robot_max_radps must be >= the floor"):
        VelocityLimitConfig(omega_robot_max_radps=0.1)


def _grid():
    return GridSpec(0.0, 0.0, 0.5, (40, 40))


def test_threat_level_ahead_and_behind():
    g = _grid()
    phi = np.zeros(g.shape)
    phi[g.world_to_cell(np.array([13.0, 10.0]))[0], g.world_to_cell(np.array([13.0, 10.0]))[1]] = 0.8
    assert threat_level(phi, g, Pose2(10.0, 10.0, 0.0)) == pytest.approx(0.8)      # 3 m ahead
    assert threat_level(phi, g, Pose2(10.0, 10.0, np.pi)) == 0.0                   # behind
    assert threat_level(phi, g, Pose2(10.0, 10.0, 0.0), lookahead_m=2.0) == 0.0    # beyond look-ahead
    path = np.array([[10.0, 10.0], [10.0, 14.0]])
    assert threat_level(phi, g, Pose2(10.0, 10.0, 0.0), path_xy_m=path) == 0.0     # path turns away
    phi2 = np.full(g.shape, np.nan)
    assert threat_level(phi2, g, Pose2(10.0, 10.0, 0.0)) == 0.0                    # unobserved
    with pytest.raises(GridError):
        threat_level(np.zeros((3, 3)), g, Pose2(1, 1, 0))


def test_obstacle_density_counts_cells():
    g = _grid()
    h = np.zeros(g.shape)
    X, Y = g.cell_centers()
    h[(X > 11.0) & (X < 12.0)] = 2.0  # a wall strip 2 cells wide
    d = obstacle_density(h, g, Pose2(10.0, 10.0, 0.0), radius_m=3.0)
    disc = (X - 10) ** 2 + (Y - 10) ** 2 <= 9
    expect = np.count_nonzero(disc & (h > 0.3)) / np.count_nonzero(disc)
    assert d == pytest.approx(expect)
    assert 0.0 < d < 1.0
    assert obstacle_density(np.zeros(g.shape), g, Pose2(10, 10, 0)) == 0.0
    assert obstacle_density(np.full(g.shape, np.nan), g, Pose2(10, 10, 0)) == 0.0
    pts = obstacle_points(h, g, Pose2(10.0, 10.0, 0.0), radius_m=3.0, max_points=5)
    assert pts.shape == (5, 2)
    assert np.all((pts[:, 0] > 11.0) & (pts[:, 0] < 12.0))
    dist = np.hypot(pts[:, 0] - 10, pts[:, 1] - 10)
    assert np.all(np.diff(dist) >= -1e-12)
    with pytest.raises(InputError, match="pose"):
        obstacle_density(h, g, (np.nan, 0.0, 0.0))
