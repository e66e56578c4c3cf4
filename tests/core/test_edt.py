"""encomp._edt.bounded_sq_edt and the cover penalty built on it equal scipy's exact EDT."""
import numpy as np
import pytest
from scipy import ndimage

from encomp._edt import bounded_sq_edt


@pytest.mark.parametrize("seed", range(3))
def test_bounded_sq_edt_is_exact_within_reach(seed):
    rng = np.random.default_rng(seed)
    for _ in range(60):
        nx, ny = rng.integers(1, 70, 2)
        m = rng.random((nx, ny)) < rng.choice([0.001, 0.01, 0.1, 0.5])
        m[rng.integers(0, nx), rng.integers(0, ny)] = True
        R = int(rng.integers(1, 12))
        got = bounded_sq_edt(m, R)
        want = np.rint(ndimage.distance_transform_edt(~m) ** 2).astype(np.int64)
        inside = want <= R * R
        np.testing.assert_array_equal(got[inside], want[inside])
        assert np.all(got[~inside] > R * R)


def test_cover_penalty_equals_the_edt_formula_bit_for_bit():
    from encomp.grid import GridSpec
    from encomp.maps import MultiMap
    from encomp.navigation import with_cover_attraction

    rng = np.random.default_rng(7)
    for _ in range(150):
        nx, ny = rng.integers(1, 80, 2)
        m = rng.random((nx, ny)) < rng.choice([0.0005, 0.005, 0.05, 0.3])
        m[rng.integers(0, nx), rng.integers(0, ny)] = True
        res = float(rng.choice([0.1, 0.25, 0.3, 0.5, 1.0]))
        near = float(rng.uniform(0.0, 3.0))
        far = near + float(rng.uniform(0.1, 3.0))
        want = np.clip((ndimage.distance_transform_edt(~m) * res - near) / (far - near), 0.0, 1.0)
        g = GridSpec(0.0, 0.0, res, (int(nx), int(ny)))
        # with φ = 0 and weight 1 the planning cost is the penalty itself: clip(0 + 1·a, 0, 1) = a
        maps = MultiMap(g, {"cover": m.astype(float), "phi": np.zeros((nx, ny))})
        got = np.asarray(with_cover_attraction(maps, 1.0, near_m=near, far_m=far)["phi"])
        assert np.array_equal(got.view(np.uint64), want.view(np.uint64))


def test_clipped_ramp_equals_the_numpy_expression_bitwise():
    from encomp._edt import bounded_sq_edt, clipped_ramp

    rng = np.random.default_rng(9)
    for _ in range(20):
        mask = rng.random(tuple(int(x) for x in rng.integers(1, 50, 2))) < rng.choice([0.0, 0.01, 0.1])
        res = float(rng.choice([0.25, 0.5, 1.0]))
        near, far = sorted(rng.uniform(0.0, 4.0, 2))
        far += 0.1
        reach = int(np.ceil(far / res)) + 1
        d2 = bounded_sq_edt(mask, reach)
        d_m = np.sqrt(d2.astype(np.float64)) * res
        d_m[d2 > reach * reach] = np.inf
        want = np.clip((d_m - near) / (far - near), 0.0, 1.0)
        got = clipped_ramp(d2, reach, res, near, far)
        np.testing.assert_array_equal(got.view(np.uint64), want.view(np.uint64))
