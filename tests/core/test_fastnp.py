"""encomp._fastnp.nan_to_num returns numpy's nan_to_num bit for bit."""
import numpy as np
import pytest

from encomp._fastnp import nan_to_num


@pytest.mark.parametrize("seed", range(3))
def test_nan_to_num_equals_numpy_bitwise(seed):
    rng = np.random.default_rng(seed)
    specials = np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, 1e308, -5e-324, np.float64("-nan")])
    for shape in [(7,), (31, 17), (3, 4, 5)]:
        a = rng.normal(size=shape)
        flat = a.reshape(-1)
        idx = rng.integers(0, flat.size, flat.size // 2)
        flat[idx] = rng.choice(specials, len(idx))
        for x in (a, np.asfortranarray(a), a[..., ::2] if a.ndim > 1 else a[::2]):
            for kw in ({}, {"nan": 0.5, "posinf": 0.0}, {"nan": 1.0, "posinf": -2.0, "neginf": 3.0}):
                want = np.nan_to_num(x, **kw)
                got = nan_to_num(x, **kw)
                assert got.shape == want.shape and got.dtype == want.dtype
                assert got.flags.c_contiguous == want.flags.c_contiguous
                np.testing.assert_array_equal(got.view(np.uint64), want.view(np.uint64))  # NaN payloads, signed zeros
                assert got is not x


def test_other_dtypes_go_to_numpy():
    a = np.array([np.nan, 1.0, np.inf], dtype=np.float32)
    np.testing.assert_array_equal(nan_to_num(a, nan=2.0), np.nan_to_num(a, nan=2.0))
    assert nan_to_num(a).dtype == np.float32


@pytest.mark.parametrize("seed", range(3))
def test_nanmedian_equals_numpy_bitwise(seed):
    from encomp._fastnp import nanmedian

    rng = np.random.default_rng(seed)
    for _ in range(300):
        shape = tuple(int(x) for x in rng.integers(1, 40, int(rng.integers(1, 3))))
        a = rng.normal(size=shape) * rng.choice([1.0, 1e-3, 1e6])
        if rng.random() < 0.3:
            a = np.round(a, 1)  # ties
        if rng.random() < 0.2:
            a[rng.random(shape) < 0.5] = rng.choice([0.0, -0.0])  # signed zeros
        if rng.random() < 0.1:
            a[rng.random(shape) < 0.1] = rng.choice([np.inf, -np.inf])
        a[rng.random(shape) < rng.choice([0.0, 0.5, 0.97])] = np.nan
        if not np.isfinite(a).any():
            continue
        want = float(np.nanmedian(a))
        assert np.float64(nanmedian(a)).view(np.uint64) == np.float64(want).view(np.uint64)
    with pytest.warns(RuntimeWarning, match="All-NaN"):  # numpy's answer and warning for no values
        assert np.isnan(nanmedian(np.array([1.0, np.nan])[1:]))
