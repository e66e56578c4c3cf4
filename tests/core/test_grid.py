import numpy as np
import pytest
from hypothesis import given, strategies as st

from encomp import GridSpec, MultiMap, Pose2, Trajectory
from encomp.errors import GridError, InputError


@pytest.fixture
def g():
    # 4 cells along x (0..0.4 m), 3 along y (-0.3..0 m), δ = 0.1 m
    return GridSpec(0.0, -0.3, 0.1, (4, 3))


def test_paper_projection_axis_convention(g):
    # i = floor((x - x_min)/δ) on axis 0, j = floor((y - y_min)/δ) on axis 1
    assert g.world_to_cell([0.05, -0.25]).tolist() == [0, 0]
    assert g.world_to_cell([0.35, -0.05]).tolist() == [3, 2]  # last row and column
    assert g.world_to_cell([0.25, -0.15]).tolist() == [2, 1]


def test_points_exactly_on_boundaries(g):
    assert g.world_to_cell([0.0, -0.3]).tolist() == [0, 0]  # lower-left corner is inside
    assert g.world_to_cell([0.3, -0.2]).tolist() == [3, 1]  # inner boundary -> higher cell (0.3/0.1 = 2.999..)
    assert g.world_to_cell([0.1, -0.1]).tolist() == [1, 2]
    # the upper outer edges are outside (half-open cells)
    assert not g.contains(np.array([0.4, -0.2]))
    assert not g.contains(np.array([0.2, 0.0]))
    assert g.contains(np.array([0.4 - 1e-6, -1e-6]))


def test_outside_points(g):
    pts = np.array([[-0.01, -0.2], [0.2, -0.31], [0.5, -0.1], [np.nan, 0.0], [np.inf, -0.1]])
    assert not g.contains(pts).any()


def test_cell_centres_round_trip(g):
    ij = np.array([[0, 0], [3, 2], [1, 2], [3, 0]])
    assert (g.world_to_cell(g.cell_to_world(ij)) == ij).all()
    X, Y = g.cell_centers()
    assert X.shape == g.shape and X[0, 0] == pytest.approx(0.05) and Y[3, 2] == pytest.approx(-0.05)


@given(st.floats(-50, 50), st.floats(-50, 50), st.floats(0.05, 3.0), st.integers(1, 300), st.integers(1, 300))
def test_centres_map_to_their_cell(x0, y0, res, nx, ny):
    g = GridSpec(x0, y0, res, (nx, ny))
    ij = np.array([[0, 0], [nx - 1, ny - 1], [nx // 2, ny // 3]])
    assert (g.world_to_cell(g.cell_to_world(ij)) == ij).all()


def test_from_bounds_covers_extent():
    g = GridSpec.from_bounds(0, 0, 100, 50, 0.5)
    assert g.shape == (200, 100) and g.x_max_m == 100 and g.y_max_m == 50


@pytest.mark.parametrize("kw, word", [
    (dict(resolution_m=0.0), "resolution_m"), (dict(resolution_m=-1.0), "resolution_m"),
    (dict(shape=(0, 3)), "shape"), (dict(shape=(2,)), "shape"), (dict(x_min_m=float("nan")), "x_min_m"),
    (dict(shape=(2.5, 3)), "shape"), (dict(frame_id=""), "frame_id"),
])
def test_invalid_grid_names_field(kw, word):
    args = dict(x_min_m=0.0, y_min_m=0.0, resolution_m=0.1, shape=(4, 3))
    args.update(kw)
    with pytest.raises(GridError, match=word):
        GridSpec(**args)


def test_grid_is_frozen(g):
    with pytest.raises(Exception):
        g.resolution_m = 1.0


def test_multimap_validates_and_samples(g):
    h = np.arange(12, dtype=float).reshape(4, 3)
    m = MultiMap(g, {"height": h})
    assert m.sample("height", np.array([[0.35, -0.05], [9.0, 9.0]])).tolist()[0] == 11.0
    assert np.isnan(m.sample("height", np.array([[9.0, 9.0]]))[0])
    with pytest.raises(GridError, match="cover"):
        MultiMap(g, {"cover": np.zeros((3, 4))})
    with pytest.raises(KeyError, match="traversable"):
        m["traversable"]
    assert m.with_layers(cover=np.zeros(g.shape)).stack(["height", "cover"]).shape == (2, 4, 3)


def test_pose_compose_inverse_between():
    a, b = Pose2(1.0, 2.0, 0.5), Pose2(-3.0, 0.5, -2.0)
    d = a.between(b)
    c = a.compose(d)
    assert (c.x_m, c.y_m) == pytest.approx((b.x_m, b.y_m)) and c.yaw_rad == pytest.approx(b.yaw_rad)
    with pytest.raises(InputError, match="x_m"):
        Pose2(float("nan"), 0.0)


def test_trajectory_validation():
    t = Trajectory(np.array([0.0, 0.1]), np.zeros((2, 3)), np.zeros((2, 2)))
    assert len(t) == 2 and t.duration_s == pytest.approx(0.1)
    with pytest.raises(InputError, match="strictly increasing"):
        Trajectory(np.array([0.0, 0.0]), np.zeros((2, 3)), np.zeros((2, 2)))
    with pytest.raises(InputError, match="poses"):
        Trajectory(np.array([0.0, 0.1]), np.zeros((2, 2)), np.zeros((2, 2)))
