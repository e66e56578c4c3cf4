"""The planner's speed-ups return exactly what the code they replace returned."""
import numpy as np
import pytest
from scipy import ndimage

from encomp.errors import InputError

from planners.roadmap import (any_hausdorff_below, csr_adjacency, dijkstra_path, dijkstra_path_h, dilate_square,
                              hausdorff_below, heuristic_to)


@pytest.mark.parametrize("seed", range(4))
def test_dilate_square_equals_maximum_filter(seed):
    rng = np.random.default_rng(seed)
    for _ in range(50):
        nx, ny = rng.integers(1, 60, 2)
        m = rng.random((nx, ny)) < rng.choice([0.001, 0.01, 0.1, 0.5])
        r = int(rng.integers(1, 12))
        np.testing.assert_array_equal(dilate_square(m, r), ndimage.maximum_filter(m.view(np.uint8), size=2 * r + 1) > 0)


def _csr_argsort(n, edges):
    """The CSR adjacency as first written: a stable argsort of the sources."""
    E = edges.shape[0]
    src = np.concatenate([edges[:, 0], edges[:, 1]])
    dst = np.concatenate([edges[:, 1], edges[:, 0]])
    ids = np.concatenate([np.arange(E), np.arange(E)])
    order = np.argsort(src, kind="stable")
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n), out=indptr[1:])
    return indptr, dst[order].astype(np.int64), ids[order].astype(np.int64)


@pytest.mark.parametrize("seed", range(4))
def test_counting_csr_equals_stable_argsort(seed):
    rng = np.random.default_rng(seed)
    for _ in range(50):
        n = int(rng.integers(1, 50))
        e = rng.integers(0, n, (int(rng.integers(0, 200)), 2))
        for a, b in zip(csr_adjacency(n, e), _csr_argsort(n, e)):
            assert a.dtype == b.dtype
            np.testing.assert_array_equal(a, b)
    with pytest.raises(InputError, match=r"edges must be \(E, 2\) node indices in \[0, 3\)"):
        csr_adjacency(3, np.array([[0, 3]]))


def test_shared_heuristic_search_and_batched_separation_equal_the_originals():
    rng = np.random.default_rng(5)
    nodes = rng.uniform(0, 50, (300, 2))
    e = np.unique(np.sort(rng.integers(0, 300, (1500, 2)), axis=1), axis=0)
    e = e[e[:, 0] != e[:, 1]]
    w = np.hypot(*(nodes[e[:, 0]] - nodes[e[:, 1]]).T) * rng.uniform(1.0, 5.0, len(e))
    indptr, nbr, eid = csr_adjacency(300, e)
    for src, dst in rng.integers(0, 300, (20, 2)):
        hv = heuristic_to(nodes, dst, 1.0)
        np.testing.assert_array_equal(dijkstra_path_h(indptr, nbr, eid, w, src, dst, hv),
                                      dijkstra_path(indptr, nbr, eid, w, src, dst, nodes, 1.0))
    sets = [rng.uniform(0, 10, (int(rng.integers(2, 30)), 2)) for _ in range(6)]
    cat = np.concatenate(sets)
    off = np.cumsum([0] + [len(s) for s in sets]).astype(np.int64)
    for _ in range(30):
        a = rng.uniform(0, 10, (int(rng.integers(2, 30)), 2))
        thr = float(rng.uniform(0.5, 6.0))
        assert any_hausdorff_below(a, cat, off, thr) == any(hausdorff_below(a, s, thr) for s in sets)


def test_edge_costs_reusing_equals_edge_costs_after_edits():
    from planners.costs import edge_costs, edge_costs_reusing

    rng = np.random.default_rng(2)
    n, res = 60, 0.5
    nodes = rng.uniform(0.0, n * res, (400, 2))
    e = np.sort(rng.integers(0, 400, (2500, 2)), axis=1)
    e = e[e[:, 0] != e[:, 1]]
    phi = rng.random((n, n))
    rate = 1.0 + 10.0 * phi
    rate[rng.random((n, n)) < 0.03] = np.inf
    w = edge_costs(nodes, e, rate, phi, 0.0, 0.0, res)
    for _ in range(10):
        rate2, phi2 = rate.copy(), phi.copy()
        for i, j in rng.integers(0, n, (int(rng.integers(1, 40)), 2)):
            phi2[i, j] = rng.random()
            rate2[i, j] = np.inf if rng.random() < 0.2 else 1.0 + 10.0 * phi2[i, j]
        got = edge_costs_reusing(nodes, e, rate2, phi2, 0.0, 0.0, res, rate, phi, w)
        want = edge_costs(nodes, e, rate2, phi2, 0.0, 0.0, res)
        assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
        rate, phi, w = rate2, phi2, want


@pytest.mark.parametrize("seed", range(3))
def test_inflation_by_offsets_equals_the_thresholded_edt(seed):
    from planners.costs import inflate_blocked

    rng = np.random.default_rng(seed)
    for _ in range(100):
        nx, ny = rng.integers(1, 50, 2)
        m = rng.random((nx, ny)) < rng.choice([0.001, 0.02, 0.2, 0.7])
        m[rng.integers(0, nx), rng.integers(0, ny)] = True
        res = float(rng.choice([0.1, 0.25, 0.3, 0.5, 1.0]))
        rad = float(rng.choice([0.1, 0.33, 0.5, 0.75, 1.0, rng.uniform(0.0, 2.0)]))
        want = ndimage.distance_transform_edt(~m) * res < rad + 0.5 * res
        np.testing.assert_array_equal(inflate_blocked(m, res, rad), want)
