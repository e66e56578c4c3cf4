"""The fused map's ground and obstacle tests against canopy returns taken for ground.

A ground robot's scan often sees a canopy's underside over ground it cannot see; a
scan that labels those returns ground corrupts the fused ground (and, measured
against it, the canopy reads as a body-height obstacle). Hand-made statistics on a
1 m grid; see ``GroundConfig.fused_spread_m``/``cone_slope_deg`` and
:class:`~encomp.perception.TraversabilityConfig` (obstacles against the fused ground).
"""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from encomp.errors import ConfigError
from encomp.grid import GridSpec
from encomp.perception import GroundConfig, PerceptionConfig, TraversabilityConfig, build_layers
from encomp.perception.layers import CellStats, fused_ground

G = GridSpec(0.0, 0.0, 1.0, (7, 7))


def flat_stats(z_m=0.0, n=3) -> CellStats:
    s = CellStats.empty(G)
    s.n_all[:] = n
    s.g_n[:] = n
    s.g_sum[:] = n * z_m
    s.g_min[:] = z_m
    return s


def cfg(spread=0.3, cone=True) -> PerceptionConfig:
    # cone_slope_deg 90 turns the slope-cone test off (here only the fused map's: no scan)
    return PerceptionConfig(ground=GroundConfig(fused_spread_m=spread, cone_slope_deg=20.0 if cone else 90.0),
                            traversability=TraversabilityConfig(cover_blocks=False))


def test_cell_whose_ground_points_disagree_takes_the_lowest():
    s = flat_stats()
    # centre: two returns on the ground at 0 m and one canopy return at 3.3 m labelled ground
    s.g_sum[3, 3], s.g_n[3, 3], s.g_min[3, 3] = 3.3, 3, 0.0
    assert fused_ground(s, cfg(cone=False))[3, 3] == 0.0
    assert fused_ground(s, cfg(spread=math.inf, cone=False))[3, 3] == pytest.approx(1.1)
    # the mean alone: a 1.1 m bump; the slope across it blocks the cells around it
    trav = build_layers(s, cfg(spread=math.inf, cone=False))["traversable"]
    assert trav[3, 2] == 0.0 and trav[2, 3] == 0.0
    assert np.all(build_layers(s, cfg(cone=False))["traversable"] == 1.0)


def test_ground_above_the_slope_cone_is_unknown_not_a_wall():
    s = flat_stats()
    # centre: only a canopy underside at 3 m was labelled ground there
    s.g_sum[3, 3], s.g_n[3, 3], s.g_min[3, 3] = 9.0, 3, 3.0
    gz = fused_ground(s, cfg())
    assert np.isnan(gz[3, 3]) and np.all(gz[np.arange(7) != 3] == 0.0)
    trav = build_layers(s, cfg())["traversable"]
    assert np.isnan(trav[3, 3])
    trav[3, 3] = 1.0
    assert np.all(trav == 1.0)
    # without the cone test the 3 m "step" blocks the cells around it
    trav0 = build_layers(s, cfg(cone=False))["traversable"]
    assert trav0[2, 3] == 0.0 and trav0[3, 4] == 0.0


def test_cone_keeps_a_ramp_within_the_cone_slope():
    s = CellStats.empty(G)
    z = np.tan(np.radians(15.0)) * np.arange(7)[:, None] * np.ones((1, 7))  # 15° ramp along x
    s.n_all[:] = 3
    s.g_n[:] = 3
    s.g_sum[:] = 3 * z
    s.g_min[:] = z
    np.testing.assert_allclose(fused_ground(s, cfg()), z)


@pytest.mark.parametrize("zobs_min, blocked", [(3.1, False), (0.9, False), (0.7, True)])
def test_canopy_measured_against_a_wrong_scan_ground_is_no_obstacle(zobs_min, blocked):
    s = flat_stats()
    # a scan took 2.5 m for the ground there: its canopy returns at 3.1 m read 0.6 m high; an
    # obstacle counts only when its lowest return lies within the body (0.5 + 0.3 m) of the fused ground
    s.obst_max[3, 3], s.zobs_min[3, 3] = 0.6, zobs_min
    trav = build_layers(s, cfg())["traversable"]
    assert trav[3, 3] == (0.0 if blocked else 1.0)


def test_real_obstacle_still_blocks():
    s = flat_stats()
    s.obst_max[3, 3], s.zobs_min[3, 3] = 0.6, 0.25  # a trunk: returns from 0.25 m up
    m = build_layers(s, cfg())
    assert m["traversable"][3, 3] == 0.0
    assert m["obstacle"][3, 3] == pytest.approx(0.6)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-2.0, 5.0), min_size=1, max_size=6), st.floats(0.05, 2.0))
def test_property_fused_ground_between_lowest_and_mean(zs, spread):
    s = CellStats.empty(GridSpec(0.0, 0.0, 1.0, (1, 1)))
    s.g_n[0, 0], s.g_sum[0, 0], s.g_min[0, 0] = len(zs), sum(zs), min(zs)
    z = fused_ground(s, cfg(spread=spread))[0, 0]
    assert min(zs) - 1e-9 <= z <= sum(zs) / len(zs) + 1e-9


def test_bad_fused_spread_is_a_config_error():
    for bad in (0.0, -1.0, float("nan"), True, "0.3"):
        with pytest.raises(ConfigError, match="fused_spread_m"):
            GroundConfig(fused_spread_m=bad)


def test_returns_below_the_step_keep_their_obstacle_height():
    s = flat_stats()
    s.obst_max[3, 3] = 0.1  # a curb-height return: no body-height obstacle point (zobs_min stays inf)
    m = build_layers(s, cfg())
    assert m["obstacle"][3, 3] == pytest.approx(0.1) and m["traversable"][3, 3] == 1.0
