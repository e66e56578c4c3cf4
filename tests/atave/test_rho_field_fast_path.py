"""ρ with one τ (static threats) takes a shortcut: it must equal the
per-step loop bit for bit, on ATAVE-like fields and on odd inputs (NaN, zeros, huge, tiny)."""
import numpy as np
import pytest

from encomp.atave import rho
from encomp.atave.assess import GAMMA
from encomp.grid import GridSpec


def _loop(t, xy, gamma):
    out = np.zeros(t.shape)
    with np.errstate(invalid="ignore"):
        for k in range(len(xy)):
            np.maximum(out, (gamma ** k) * t, out=out)
    return out


@pytest.mark.parametrize("seed", range(6))
def test_field_rho_equals_the_step_loop(seed):
    rng = np.random.default_rng(seed)
    g = GridSpec(0.0, 0.0, 0.5, (30, 40))
    for _ in range(40):
        t = rng.random(g.shape) * rng.choice([1e-300, 1e-5, 1.0, 1e300])
        m = rng.random(g.shape)
        t[m < 0.05] = np.nan
        t[(m > 0.05) & (m < 0.1)] = 0.0
        t[(m > 0.1) & (m < 0.12)] = -0.0
        if rng.random() < 0.3:  # inputs off the fast path: the loop runs
            t[(m > 0.12) & (m < 0.14)] = rng.choice([np.inf, -np.inf, -1.0])
        xy = rng.uniform(0.0, 15.0, (int(rng.integers(1, 60)), 2))
        with np.errstate(invalid="ignore"):  # 0·inf on the loop path
            got = rho(t, g, xy)
        want = _loop(t, xy, GAMMA)
        assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
