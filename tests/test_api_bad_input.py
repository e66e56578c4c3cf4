"""Bad input at the public entry points: a valid result or a typed error, never a raw one.

Every public function and constructor (core types, perception, ATAVE, planners,
control, ``encomp.plan``, the Navigator) either returns a valid result or raises an
:class:`~encomp.errors.EncompError` subclass naming the argument, for any input:
NaN/inf, huge or degenerate sizes and resolutions, empty clouds, wrong shapes, values
numpy cannot read as numbers. Not a raw numpy/scipy/numba error, a hang or an
allocation sized from the input without a bound.
"""
from __future__ import annotations

from dataclasses import replace

import hypothesis.extra.numpy as hnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import encomp
from encomp.errors import EncompError, GridError, InputError
from encomp.geometry import Pose2
from encomp.grid import GridSpec
from encomp.maps import MultiMap
from encomp.navigator import NavigatorConfig

FAST = settings(max_examples=60, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
SLOW = settings(FAST, max_examples=25)

G = GridSpec(0.0, 0.0, 0.5, (20, 20))
H = np.zeros(G.shape)
H[8:10, 5:15] = 2.0

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0.0, -1.0, 1e9, -1e9, 1e-12, 1e300, 1e-300]), st.integers(-5, 10))
not_numbers = st.sampled_from(["abc", None, [], [[1.0, 2.0], [3.0]], {}, object(), b"xy", (1.0, "a")])


def arrays(max_dims: int = 3, max_side: int = 6):
    """float64 arrays of any small shape, with NaN, inf and huge values among them."""
    return hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=max_dims, min_side=0, max_side=max_side),
                      elements=st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from([0.0, 1e9, -1e9]))


junk = st.one_of(numbers, not_numbers, arrays(), st.tuples(numbers, numbers), st.tuples(numbers, numbers, numbers))


def typed_or_ok(fn, *args, **kwargs):
    """Call ``fn``; an EncompError is fine, any other exception fails the test."""
    try:
        return fn(*args, **kwargs)
    except EncompError:
        return None


# ------------------------------------------------------------------ core types
@FAST
@given(numbers, numbers, numbers, st.one_of(st.tuples(st.integers(-3, 10**9), st.integers(-3, 10**9)), junk))
def test_grid_constructors_take_any_input(x, y, r, shape):
    typed_or_ok(GridSpec, x, y, r, shape)
    typed_or_ok(GridSpec.from_bounds, x, y, x + r if isinstance(r, float) else r, 1.0, 0.5)
    typed_or_ok(GridSpec.from_bounds, 0.0, 0.0, 10.0, 10.0, r)
    typed_or_ok(GridSpec.centered, (x, y), r, 0.5)
    typed_or_ok(GridSpec.centered, (0.0, 0.0), 10.0, r)
    typed_or_ok(GridSpec.centered, shape, 10.0, 0.5)
    typed_or_ok(G.world_to_cell, shape)


@FAST
@given(junk, junk, junk)
def test_pose_and_multimap_take_any_input(a, b, c):
    typed_or_ok(Pose2.from_array, a)
    typed_or_ok(Pose2, a, b, c)
    typed_or_ok(MultiMap, G, {"height": a})
    typed_or_ok(MultiMap, b, {"height": H})
    typed_or_ok(MultiMap(G, {"height": H}).sample, "height", c)


# ------------------------------------------------------------------ perception
clouds = st.one_of(
    hnp.arrays(np.float64, st.tuples(st.integers(0, 40), st.integers(0, 5)),
               elements=st.floats(-30, 30) | st.sampled_from([np.nan, np.inf, -np.inf, 1e9])),
    junk)


@SLOW
@given(clouds, junk, junk)
def test_perception_entry_points_take_any_cloud(pts, size, goal):
    from encomp.perception import FusedMap, clean_points, critic_stack, maps_from_points, process_scan

    typed_or_ok(clean_points, pts)
    typed_or_ok(process_scan, pts)
    typed_or_ok(process_scan, np.zeros((3, 3)), bounds_xy_m=size)
    typed_or_ok(maps_from_points, pts, G)
    typed_or_ok(maps_from_points, np.zeros((3, 3)), size)
    fm = FusedMap(20.0, 0.5)
    typed_or_ok(fm.update, pts, Pose2(0.0, 0.0, 0.0))
    typed_or_ok(fm.update, np.zeros((5, 3)), size)
    mm = typed_or_ok(fm.to_multimap, goal)
    if mm is not None:
        typed_or_ok(critic_stack, mm, Pose2(0.0, 0.0), shape=size)
        typed_or_ok(critic_stack, mm, Pose2(0.0, 0.0), resolution_m=goal)


@FAST
@given(numbers, numbers, junk)
def test_fused_map_window_is_bounded_or_a_typed_error(size, res, center):
    from encomp.perception import FusedMap
    from encomp.perception.fusion import MAX_WINDOW_CELLS

    fm = typed_or_ok(FusedMap, size, res)
    if fm is not None:
        assert 1 <= fm.n <= MAX_WINDOW_CELLS
    typed_or_ok(FusedMap, 20.0, 0.5, center_xy_m=center)


def test_fused_map_too_many_cells_names_size_and_resolution():
    from encomp.perception import FusedMap

    with pytest.raises(InputError, match=r"size_m=1000000\.0 at resolution_m=0\.5 .*MAX_WINDOW_CELLS=4096"):
        FusedMap(1e6, 0.5)
    with pytest.raises(InputError, match=r"resolution_m=1e-06"):
        FusedMap(100.0, 1e-6)
    with pytest.raises(InputError, match="scan must be numeric"):
        FusedMap(20.0, 0.5).update("not a cloud", Pose2(0.0, 0.0))


# ------------------------------------------------------------------ ATAVE
@FAST
@given(junk, junk, junk, junk, junk)
def test_atave_entry_points_take_any_input(h, obs, eye, tgt, rng):
    from encomp.atave import KnownThreat, ThreatBelief, assess, line_of_sight, threat_tau, viewshed

    typed_or_ok(viewshed, h, G, (5.0, 5.0), 1.0, 0.5, 10.0)
    typed_or_ok(viewshed, H, G, obs, eye, tgt, rng)
    typed_or_ok(line_of_sight, H, G, obs, eye)
    typed_or_ok(KnownThreat, obs, eye)
    typed_or_ok(ThreatBelief.from_prior, G, [obs])
    typed_or_ok(ThreatBelief.from_probabilities, G, h)
    mm = MultiMap(G, {"height": H, "traversable": np.ones(G.shape), "cover": np.zeros(G.shape),
                      "goal_dist": np.ones(G.shape)})
    typed_or_ok(assess, mm, h)
    typed_or_ok(assess, mm, np.full(G.shape, 0.01), trajectory_xy=obs)
    typed_or_ok(threat_tau, h, G, np.full(G.shape, 0.01))


def test_line_of_sight_wrong_shape_names_the_argument():
    from encomp.atave import line_of_sight

    with pytest.raises(InputError, match=r"a_xyz must have shape \(3,\) or \(P, 3\), got \(2,\)"):
        line_of_sight(H, G, (1.0, 1.0), (5.0, 5.0, 1.0))


# ------------------------------------------------------------------ planners
@FAST
@given(junk, junk, junk, junk)
def test_planner_entry_points_take_any_input(cost, s, g, budget):
    from planners import grid_optimal
    from planners.registry import get

    typed_or_ok(grid_optimal, cost, (1, 1), (5, 5))
    typed_or_ok(grid_optimal, np.ones((10, 10)), s, g)
    typed_or_ok(grid_optimal, np.ones(G.shape), s, g, grid=G)
    mm = MultiMap(G, {"height": H, "traversable": np.ones(G.shape), "phi": np.zeros(G.shape)})
    for name in ("shortest", "phi-grid"):
        typed_or_ok(get(name).plan, mm, s, g)
        typed_or_ok(get(name).plan, mm, Pose2(1.0, 1.0), (8.0, 8.0), time_budget_s=budget)


# ------------------------------------------------------------------ control
@pytest.fixture(scope="module")
def supervisor():
    from encomp.control import SafetySupervisor

    return SafetySupervisor()


@FAST
@given(junk, junk, junk, junk, junk)
def test_control_entry_points_take_any_input(supervisor, pose, path, threat, density, cmd):
    from encomp.control import (MpcController, ReferencePath, dwa_command, f_v, obstacle_density, obstacle_points,
                                threat_level, velocity_limits)

    line = np.array([[0.0, 0.0], [5.0, 0.0]])
    # the supervisor never raises: bad input is a stop with a reason
    for dec in (supervisor.step(pose, line), supervisor.step(Pose2(0.0, 0.0), path),
                supervisor.step(Pose2(0.0, 0.0), line, threat=threat, density=density),
                supervisor.step(Pose2(0.0, 0.0), line, current_command=cmd, obstacles_xy_m=path)):
        assert np.all(np.isfinite(dec.command))
    typed_or_ok(dwa_command, pose, cmd, path, threat, v_max_mps=1.0, omega_max_radps=1.0)
    typed_or_ok(dwa_command, (0.0, 0.0, 0.0), (0.0, 0.0), (1.0, 0.0), None, v_max_mps=threat, omega_max_radps=1.0)
    typed_or_ok(threat_level, path, G, pose)
    typed_or_ok(threat_level, np.zeros(G.shape), G, Pose2(1.0, 1.0), path_xy_m=path)
    typed_or_ok(obstacle_density, path, G, Pose2(1.0, 1.0), radius_m=threat)
    typed_or_ok(obstacle_points, H, G, pose, radius_m=threat)
    typed_or_ok(f_v, threat, density)
    typed_or_ok(velocity_limits, threat, density)
    typed_or_ok(ReferencePath, path)
    typed_or_ok(supervisor.mpc.solve, pose, ReferencePath(line), v_max_mps=1.0, omega_max_radps=1.0,
                current_command=cmd, obstacles_xy_m=path)
    assert isinstance(MpcController, type)


# ------------------------------------------------------------------ encomp.plan
def _cloud():
    from encomp.perception.synthetic import lattice_box, lattice_ground

    return np.concatenate([lattice_ground(-6, 6, -6, 6, 0.3), lattice_box(1, 2, 1, 2, 0, 1, 0.1)])


CLOUD = _cloud()
PLAN_CFG = NavigatorConfig().with_overrides(use_critic=False, planner="shortest", map_size_m=16.0)
finite_xy = st.tuples(st.floats(-8, 8), st.floats(-8, 8))
far_xy = st.tuples(st.sampled_from([600.0, 1e4, 1e9, -1e12, 1e300]), st.floats(-8, 8))
any_xy = st.one_of(finite_xy, far_xy, st.tuples(numbers, numbers), junk)


@SLOW
@given(st.one_of(st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-4, 4)), any_xy, junk), any_xy)
def test_plan_takes_any_pose_and_goal(pose, goal):
    p = typed_or_ok(encomp.plan, cloud=CLOUD, pose=pose, goal_xy=goal, threats=[(3.0, 3.0)], config=PLAN_CFG)
    if p is not None:
        assert p.path_m.ndim == 2 and p.path_m.shape[1] == 2 and np.all(np.isfinite(p.command))


@SLOW
@given(clouds, junk, junk)
def test_plan_takes_any_cloud_threats_and_command(cloud, threats, cmd):
    typed_or_ok(encomp.plan, cloud=cloud, pose=(0.0, 0.0, 0.0), goal_xy=(4.0, 0.0), threats=[(3.0, 3.0)],
                config=PLAN_CFG)
    typed_or_ok(encomp.plan, cloud=CLOUD, pose=(0.0, 0.0, 0.0), goal_xy=(4.0, 0.0), threats=threats, config=PLAN_CFG)
    typed_or_ok(encomp.plan, cloud=CLOUD, pose=(0.0, 0.0, 0.0), goal_xy=(4.0, 0.0), threats=[(3.0, 3.0)],
                config=PLAN_CFG, current_command=cmd, planner=threats if not isinstance(threats, str) else None)


@SLOW
@given(numbers, numbers)
def test_plan_window_sizes_are_bounded_or_a_typed_error(size, res):
    try:
        cfg = NavigatorConfig().with_overrides(use_critic=False, planner="shortest", map_size_m=size,
                         map_resolution_m=res)
    except EncompError:
        return
    typed_or_ok(encomp.plan, cloud=CLOUD, pose=(0.0, 0.0, 0.0), goal_xy=(4.0, 0.0), threats=[(3.0, 3.0)], config=cfg)


# ------------------------------------------------------------------ Navigator
@pytest.fixture(scope="module")
def context():
    from encomp.types import MissionContext
    from encomp.sim import load_scenario

    return MissionContext.from_scenario(load_scenario("urban"), 0.1, 0)


@FAST
@given(junk, junk, junk, junk)
def test_navigator_reset_takes_any_context(context, goal, start, threats, dt):
    from encomp.navigator import Navigator

    nav = Navigator(planner="shortest", use_critic=False)
    # a MissionContext checks its fields when it is made, the Navigator what it is given
    for change in ({"goal_xy": goal}, {"start": start}, {"known_threats_xy": threats},
                   {"known_threats_range_m": threats}, {"known_threats_eye_m": threats}, {"dt_s": dt},
                   {"bounds_m": threats}, {"seed": dt}):
        typed_or_ok(lambda: nav.reset(replace(context, **change)))
    typed_or_ok(nav.reset, start)
    typed_or_ok(Navigator, planner="shortest", map_size_m=dt)
    typed_or_ok(Navigator, planner="shortest", map_resolution_m=dt)


def test_navigator_far_goal_is_goal_error_before_any_allocation(context):
    from encomp.navigator import Navigator

    nav = Navigator(planner="shortest", use_critic=False)
    with pytest.raises(encomp.GoalError, match=r"context\.goal_xy=\(1e\+09, 58\).*max_goal_distance_m=500"):
        nav.reset(replace(context, goal_xy=(1e9, 58.0)))
    with pytest.raises(encomp.ConfigError, match=r"NavigatorConfig has no setting 'no_such'"):
        Navigator(no_such=1)
    with pytest.raises(InputError, match="obs must be an Observation"):
        nav.reset(context)
        nav.act("not an observation")


def test_grid_centered_degenerate_sizes_name_the_argument():
    for args, name in ((((0.0, 0.0), float("inf"), 0.5), "size_m"), (((0.0, 0.0), 10.0, 0.0), "resolution_m"),
                       (((0.0, 0.0), 10.0, 1e-320), "infinite number of cells"),
                       (((np.nan, 0.0), 10.0, 0.5), "center_xy_m")):
        with pytest.raises(GridError, match=name):
            GridSpec.centered(*args)
