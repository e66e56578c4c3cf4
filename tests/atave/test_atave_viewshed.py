"""Viewshed: hand-checkable cases, the NaN rule, properties and bad input."""
import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from encomp.atave import line_of_sight, viewshed, viewshed_many
from encomp.errors import EncompError, GridError, InputError
from encomp.grid import GridSpec

G = GridSpec(0.0, 0.0, 1.0, (21, 21))


def _center(ij):
    return G.cell_to_world(np.array(ij, dtype=float))


@pytest.mark.parametrize("method", ["sweep", "exact"])
def test_flat_ground_everything_within_range_visible(method):
    h = np.zeros(G.shape)
    obs = _center((10, 10))
    v = viewshed(h, G, obs, 1.7, 0.5, 7.0, method=method)
    X, Y = G.cell_centers()
    within = np.hypot(X - obs[0], Y - obs[1]) <= 7.0
    assert np.array_equal(v, within)
    assert v.sum() == within.sum() > 100


@pytest.mark.parametrize("method", ["sweep", "exact"])
def test_wall_hides_the_cells_behind_it(method):
    h = np.zeros(G.shape)
    h[10, :] = 5.0  # a wall across the map at i = 10
    v = viewshed(h, G, _center((3, 10)), 1.7, 0.5, 100.0, method=method)
    assert v[:10].all()          # in front of the wall: all seen
    assert v[10].all()           # the wall's own face (top) is seen
    assert not v[11:].any()      # behind it: nothing


@pytest.mark.parametrize("method", ["sweep", "exact"])
def test_hill_shadow_by_hand(method):
    # ridge of 3 m at i = 10; eye 10 m above flat ground at i = 0.
    # Slope to the ridge top (3 - 10)/10 = -0.7; a 0.5 m target at distance d is
    # seen when (0.5 - 10)/d >= -0.7, i.e. d >= 13.57: i = 11..13 hidden, 14.. seen.
    h = np.zeros(G.shape)
    h[10, :] = 3.0
    v = viewshed(h, G, _center((0, 10)), 10.0, 0.5, 100.0, method=method)
    col = v[:, 10]
    assert col[:11].all()
    assert not col[11:14].any()
    assert col[14:].all()


def test_sweep_agrees_with_exact_on_rough_terrain():
    rng = np.random.default_rng(3)
    g = GridSpec(0, 0, 0.5, (80, 80))
    from scipy.ndimage import gaussian_filter
    h = gaussian_filter(rng.normal(size=g.shape), 4) * 8
    h[rng.random(g.shape) < 0.03] += 3.0
    obs = rng.uniform(2, 38, (6, 2))
    a = viewshed_many(h, g, obs, 1.7, 0.5, 30.0, method="sweep")
    b = viewshed_many(h, g, obs, 1.7, 0.5, 30.0, method="exact")
    assert a.shape == (6, 80, 80) and a.dtype == bool
    # spiky terrain (3 % of cells carry 3 m posts) is the hard case: measured 0.960
    assert (a == b).mean() >= 0.95


def test_nan_cells_never_block_and_take_the_last_known_height():
    h = np.zeros(G.shape)
    h[10, :] = np.nan          # unknown strip: open ground assumed
    v = viewshed(h, G, _center((3, 10)), 1.7, 0.5, 100.0, method="exact")
    assert v.all()
    # an unknown cell behind a wall: its surface is the last known height (the wall
    # top, 5 m) so a 0.5 m target above it pokes over the wall
    h2 = np.zeros(G.shape)
    h2[10, :] = 5.0
    h2[11, 10] = np.nan
    v2 = viewshed(h2, G, _center((3, 10)), 1.7, 0.5, 100.0, method="exact")
    assert v2[11, 10] and not v2[12, 10]


def test_observer_on_unknown_cell_stands_on_nearby_median():
    h = np.full(G.shape, 2.0)
    h[10, 10] = np.nan
    v = viewshed(h, G, _center((10, 10)), 1.0, 0.0, 100.0)
    assert v.all()  # eye at 3 m over a 2 m plateau: everything seen


def test_multi_observer_matches_single():
    rng = np.random.default_rng(0)
    h = rng.uniform(0, 3, G.shape)
    obs = np.array([_center((2, 3)), _center((15, 9)), _center((7, 19))])
    many = viewshed_many(h, G, obs, [1.0, 2.0, 3.0], 0.3, [5.0, 8.0, 30.0])
    for k in range(3):
        one = viewshed(h, G, obs[k], [1.0, 2.0, 3.0][k], 0.3, [5.0, 8.0, 30.0][k])
        assert np.array_equal(many[k], one)


# ------------------------------------------------------------------ properties
small = GridSpec(0.0, 0.0, 1.0, (9, 9))
heights = arrays(np.float64, small.shape, elements=st.floats(0.0, 4.0, allow_nan=False))


@settings(max_examples=40, deadline=None)
@given(h=heights, oi=st.integers(0, 8), oj=st.integers(0, 8), ci=st.integers(0, 8), cj=st.integers(0, 8),
       dz=st.floats(0.1, 5.0), method=st.sampled_from(["sweep", "exact"]))
def test_raising_an_obstacle_never_adds_visibility(h, oi, oj, ci, cj, dz, method):
    assume((ci, cj) != (oi, oj))  # raising the observer's own cell lifts its eye
    obs = small.cell_to_world(np.array([oi, oj], float))
    before = viewshed(h, small, obs, 1.5, 0.5, 20.0, method=method)
    h2 = h.copy()
    h2[ci, cj] += dz
    after = viewshed(h2, small, obs, 1.5, 0.5, 20.0, method=method)
    other = np.ones(small.shape, bool)
    other[ci, cj] = False  # the raised cell itself grows taller, so may become visible
    assert not (after & ~before & other).any()


@settings(max_examples=40, deadline=None)
@given(h=heights, a=st.tuples(st.integers(0, 8), st.integers(0, 8)),
       b=st.tuples(st.integers(0, 8), st.integers(0, 8)), z=st.floats(0.1, 3.0))
def test_line_of_sight_symmetric_with_equal_heights(h, a, b, z):
    pa = small.cell_to_world(np.array(a, float))
    pb = small.cell_to_world(np.array(b, float))
    ab = viewshed(h, small, pa, z, z, 50.0, method="exact")[b]
    ba = viewshed(h, small, pb, z, z, 50.0, method="exact")[a]
    assert ab == ba
    za, zb = h[a] + z, h[b] + z
    f = line_of_sight(h, small, [[*pa, za]], [[*pb, zb]])[0]
    r = line_of_sight(h, small, [[*pb, zb]], [[*pa, za]])[0]
    assert f == r


# ------------------------------------------------------------------ bad input
def test_observer_outside_grid_names_argument_and_value():
    with pytest.raises(InputError, match=r"observer_xy\[0\] = \[30.0, 5.0\] is outside"):
        viewshed(np.zeros(G.shape), G, (30.0, 5.0), 1.7, 0.5, 10.0)


@pytest.mark.parametrize("rng_m", [0.0, -3.0, float("nan")])
def test_non_positive_range_rejected(rng_m):
    with pytest.raises(InputError, match="max_range_m"):
        viewshed(np.zeros(G.shape), G, (5.0, 5.0), 1.7, 0.5, rng_m)


def test_grid_mismatch_and_bad_values():
    with pytest.raises(GridError, match=r"height_m has shape \(5, 5\)"):
        viewshed(np.zeros((5, 5)), G, (5.0, 5.0), 1.7, 0.5, 10.0)
    with pytest.raises(InputError, match="target_height_m must be >= 0, got -1"):
        viewshed(np.zeros(G.shape), G, (5.0, 5.0), 1.7, -1, 10.0)
    h = np.zeros(G.shape)
    h[2, 3] = np.inf
    with pytest.raises(InputError, match=r"finite or NaN.*\(2, 3\)"):
        viewshed(h, G, (5.0, 5.0), 1.7, 0.5, 10.0)
    with pytest.raises(InputError, match="NaN .*everywhere"):
        viewshed(np.full(G.shape, np.nan), G, (5.0, 5.0), 1.7, 0.5, 10.0)
    with pytest.raises(InputError, match="method"):
        viewshed(np.zeros(G.shape), G, (5.0, 5.0), 1.7, 0.5, 10.0, method="magic")
    with pytest.raises(InputError, match=r"eye_height_m must be a scalar or have shape \(2,\)"):
        viewshed_many(np.zeros(G.shape), G, [(5.0, 5.0), (6, 6)], [1.0, 2.0, 3.0], 0.5, 10.0)
    with pytest.raises(EncompError):
        viewshed(np.zeros(G.shape), "not a grid", (5.0, 5.0), 1.7, 0.5, 10.0)


@settings(max_examples=40, deadline=None)
@given(nx=st.integers(1, 40), ny=st.integers(1, 40), fo=st.tuples(st.floats(0, 0.999), st.floats(0, 0.999)),
       rng_m=st.floats(0.3, 60.0), rays=st.integers(1, 3), method=st.sampled_from(["sweep", "exact"]))
def test_flat_ground_any_grid_every_cell_in_range_is_reached(nx, ny, fo, rng_m, rays, method):
    g = GridSpec(-3.0, 2.0, 0.5, (nx, ny))
    obs = np.array([g.x_min_m + fo[0] * nx * 0.5, g.y_min_m + fo[1] * ny * 0.5])
    v = viewshed(np.zeros(g.shape), g, obs, 1.7, 0.5, rng_m, method=method, rays_per_cell=rays)
    c = g.cell_to_world(g.world_to_cell(obs))
    X, Y = g.cell_centers()
    assert np.array_equal(v, np.hypot(X - c[0], Y - c[1]) <= rng_m * (1 + 1e-12))


def test_overhang_blocks_only_between_underside_and_top():
    h = np.zeros(G.shape)
    ground = np.zeros(G.shape)
    under = np.full(G.shape, np.nan)
    h[10, :] = 6.0        # a canopy strip from 3 m to 6 m, open below
    under[10, :] = 3.0
    for method in ("sweep", "exact"):
        low = viewshed(h, G, _center((3, 10)), 1.7, 0.5, 100.0, method=method, ground_m=ground, underside_m=under)
        assert low[11:].all()          # the sight lines pass under the crowns
        solid = viewshed(h, G, _center((3, 10)), 1.7, 0.5, 100.0, method=method)
        assert not solid[11:].any()    # without the underside layer the strip is a wall
        high = viewshed(h, G, _center((3, 10)), 1.7, 4.0, 100.0, method=method, ground_m=ground, underside_m=under)
        assert not high[11:14, 10].any()  # a 4 m target just behind: its line runs through the crown
    with pytest.raises(InputError, match="underside_m needs ground_m"):
        viewshed(h, G, _center((3, 10)), 1.7, 0.5, 100.0, underside_m=under)
