"""encomp._memo: content-keyed memo of pure functions (hits are bitwise what a call returns)."""
import numpy as np

from encomp._memo import LastResults, same_bits


def test_same_bits_compares_shape_dtype_and_bits():
    a = np.array([1.0, np.nan, 0.0])
    assert same_bits(a, a.copy())
    assert not same_bits(a, np.array([1.0, np.nan, -0.0]))  # signed zero differs: a miss, never a wrong hit
    assert not same_bits(a, a.astype(np.float32))
    assert not same_bits(a, a[None])
    assert same_bits(np.zeros((2, 3), bool), np.zeros((2, 3), bool))
    assert same_bits(None, None) and not same_bits(None, a)
    assert same_bits(0.5, 0.5) and not same_bits(0.0, -0.0) and not same_bits(float("nan"), float("nan"))
    assert not same_bits(1, 1.0)
    assert same_bits(np.asfortranarray(np.eye(3)), np.eye(3))


def test_hits_return_copies_and_mutation_does_not_leak():
    calls = []

    def f(x, k):
        calls.append(1)
        return x * k

    m = LastResults(f, size=2)
    x = np.arange(6.0).reshape(2, 3)
    r1 = m(x, 2.0)
    r1[0, 0] = 99.0  # the caller owns its result
    r2 = m(x, 2.0)
    assert len(calls) == 1 and r2[0, 0] == 0.0
    x[1, 1] = -1.0  # input changed in place: a miss, the right answer
    r3 = m(x, 2.0)
    assert len(calls) == 2 and r3[1, 1] == -2.0
    m(x, 3.0)
    m(np.arange(6.0).reshape(2, 3), 2.0)  # the first key fell out (size 2)
    assert len(calls) == 4
    assert m.hits == 1 and m.misses == 4


def test_planner_memos_equal_fresh_computation():
    from planners.costs import CostConfig, _inflate_uncached, _rate_field_uncached, inflate_blocked, rate_field

    rng = np.random.default_rng(0)
    obst = rng.random((40, 50)) < 0.05
    phi = rng.random((40, 50))
    phi[rng.random((40, 50)) < 0.1] = np.nan
    cfg = CostConfig()
    for _ in range(3):
        b = inflate_blocked(obst, 0.5, 0.33)
        np.testing.assert_array_equal(b, _inflate_uncached(obst, 0.5, 0.33))
        r = rate_field(phi, b, cfg)
        np.testing.assert_array_equal(r, _rate_field_uncached(phi, b, cfg, "phi"))
        obst[rng.integers(0, 40), rng.integers(0, 50)] ^= True
