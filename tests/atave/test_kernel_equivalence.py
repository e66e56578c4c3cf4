"""ATAVE kernels rewritten for speed equal the straightforward loops they replace, bit for bit
(the τ fold: tests/atave/test_tau_loop_reference.py)."""
import numpy as np

from encomp.atave import AtaveConfig, vantage_weights
from encomp.grid import GridSpec


def _box_sum_clip_ref(x, k):
    """Column-by-column running sums (the original loop order)."""
    nx, ny = x.shape
    tmp = np.empty((nx, ny))
    for i in range(nx):
        acc = 0.0
        for j in range(min(k, ny)):
            acc += x[i, j]
        for j in range(ny):
            if j + k < ny:
                acc += x[i, j + k]
            if j - k - 1 >= 0:
                acc -= x[i, j - k - 1]
            tmp[i, j] = acc
    out = np.empty((nx, ny))
    for j in range(ny):
        acc = 0.0
        for i in range(min(k, nx)):
            acc += tmp[i, j]
        for i in range(nx):
            if i + k < nx:
                acc += tmp[i + k, j]
            if i - k - 1 >= 0:
                acc -= tmp[i - k - 1, j]
            out[i, j] = min(max(acc, 0.0), 1.0)
    return out


def test_vantage_weights_equal_the_column_loop_box_sum():
    rng = np.random.default_rng(0)
    for _ in range(60):
        nx, ny = (int(v) for v in rng.integers(1, 40, 2))
        k = int(rng.integers(0, 8))
        x = rng.random((nx, ny)) ** 3 * rng.choice([1e-3, 0.3, 1.0])
        got = vantage_weights(x, GridSpec(0.0, 0.0, 0.5, (nx, ny)), AtaveConfig(vantage_radius_m=0.5 * k))
        assert np.array_equal(got.view(np.uint64), _box_sum_clip_ref(x, k).view(np.uint64))
