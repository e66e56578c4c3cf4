"""ATAVE kernels rewritten for speed equal the straightforward loops they replace, bit for bit."""
import importlib

import numpy as np

A = importlib.import_module("encomp.atave.assess")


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


def test_box_sum_clip_equals_the_column_loop():
    rng = np.random.default_rng(0)
    for _ in range(60):
        nx, ny = rng.integers(1, 40, 2)
        k = int(rng.integers(0, 8))
        x = rng.random((nx, ny)) ** 3 * rng.choice([1e-3, 0.3, 1.0])
        got = np.empty((nx, ny))
        A._box_sum_clip(x, k, got)
        assert np.array_equal(got.view(np.uint64), _box_sum_clip_ref(x, k).view(np.uint64))


def test_fold_equals_the_branchy_loop():
    rng = np.random.default_rng(1)
    for _ in range(40):
        nx, ny = rng.integers(1, 40, 2)
        tau = rng.random((nx, ny)) * rng.choice([0.0, 0.5, 1.0])
        vis = (rng.random((nx, ny)) < 0.4).astype(np.uint8)
        w = float(rng.random())
        i0, j0 = int(rng.integers(0, nx)), int(rng.integers(0, ny))
        i1, j1 = int(rng.integers(i0, nx)), int(rng.integers(j0, ny))
        for noisy in (False, True):
            want = tau.copy()
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    if vis[i, j]:
                        if noisy:
                            want[i, j] = 1.0 - (1.0 - want[i, j]) * (1.0 - w)
                        elif w > want[i, j]:
                            want[i, j] = w
            got = tau.copy()
            A._fold(got, vis, w, i0, i1, j0, j1, noisy)
            assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
