"""Each stage reproduces its stored output on its stored input (``stages.py``).

Tolerances fit each stage's numerics across CPUs and C libraries: the stages are
deterministic on one machine, and a different machine changes at most the last
bits of transcendental functions (the C library picks FMA or SSE2 variants of
``exp``/``sin``/``atan2`` by CPU) and float32 convolution kernels (oneDNN picks
AVX2 or AVX-512). Discrete decisions (a cell classified as cover, a sight line
that grazes a wall) may flip where a value sits on a threshold, so map layers
allow a few cells in a thousand to differ; any real change of behaviour moves
far more.
"""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import stages as S  # noqa: E402  (same folder)

#: map layers: values within ATOL, except at most this share of cells
CELL_ATOL = 1e-6
CELL_SHARE = 2e-3


@pytest.fixture(scope="module")
def stored():
    with np.load(S.INPUTS) as i, np.load(S.OUTPUTS) as o:
        return {**{k: i[k] for k in i.files}, **{k: o[k] for k in o.files}}


def assert_layer_close(name: str, got, want) -> None:
    got, want = np.asarray(got, float), np.asarray(want, float)
    assert got.shape == want.shape, f"{name}: shape {got.shape} != stored {want.shape}"
    both_nan = np.isnan(got) & np.isnan(want)
    off = ~both_nan & ~(np.abs(got - want) <= CELL_ATOL)
    share = off.sum() / off.size
    assert share <= CELL_SHARE, (f"{name}: {off.sum()} of {off.size} cells differ from the stored output "
                                 f"by more than {CELL_ATOL} (max {np.nanmax(np.abs(got - want)):.3g})")


@pytest.mark.parametrize("name", sorted(S.SCENES))
def test_perception_reproduces_the_stored_maps(stored, name):
    maps = S.perception_stage(stored, name)
    want = {k[len(f"{name}.perception."):] for k in stored if k.startswith(f"{name}.perception.")} - {"grid"}
    assert set(maps) - set(S.GOAL_LAYERS) == want
    np.testing.assert_allclose(stored[f"{name}.perception.grid"],
                               [maps.grid.x_min_m, maps.grid.y_min_m, maps.grid.resolution_m, *maps.grid.shape])
    for k in sorted(want):
        assert_layer_close(f"{name} perception {k}", maps[k], stored[f"{name}.perception.{k}"])


@pytest.mark.parametrize("name", sorted(S.SCENES))
def test_atave_reproduces_tau_and_phi_on_the_stored_maps(stored, name):
    maps = S.atave_stage(stored, name, S.perception_maps(stored, name))
    for k in S.ATAVE_LAYERS:
        assert_layer_close(f"{name} atave {k}", maps[k], stored[f"{name}.atave.{k}"])


@pytest.mark.parametrize("planner", S.PLANNERS)
@pytest.mark.parametrize("name", sorted(S.SCENES))
def test_planner_reproduces_the_stored_candidates(stored, name, planner):
    res = S.planner_stage(stored, name, S.atave_maps(stored, name), planner)
    key = f"{name}.{planner}"
    cost = np.array([c.cost for c in res.candidates], float)
    want_cost = stored[f"{key}.cand_cost"]
    assert len(cost) == len(want_cost), f"{key}: {len(cost)} candidates, stored {len(want_cost)}"
    np.testing.assert_allclose(cost, want_cost, rtol=1e-6, err_msg=f"{key}: candidate costs")
    path, want = np.asarray(res.path_m, float).reshape(-1, 2), stored[f"{key}.path"]
    assert path.shape == want.shape, f"{key}: chosen path has {len(path)} points, stored {len(want)}"
    np.testing.assert_allclose(path, want, atol=1e-6, err_msg=f"{key}: chosen path")


@pytest.mark.parametrize("name", sorted(S.SCENES))
def test_critic_reproduces_the_stored_values(stored, name):
    q = S.critic_stage(stored, name, S.atave_maps(stored, name), S.stored_candidates(stored, f"{name}.encomp"))
    want = stored[f"{name}.critic.q"]
    # float32 network; oneDNN's AVX2 and AVX-512 kernels differ by ~4e-7 here
    np.testing.assert_allclose(q, want, rtol=1e-4, atol=1e-4 * np.abs(want).max())
    assert np.argmax(q) == np.argmax(want) or np.isclose(q.max(), q[np.argmax(want)], rtol=1e-4)


@pytest.mark.parametrize("name", sorted(S.SCENES))
def test_control_reproduces_the_stored_command(stored, name):
    got = S.control_stage(stored, name, S.atave_maps(stored, name), stored[f"{name}.encomp.path"])
    # v, ω, v_max, ω_max, threat level, obstacle density
    np.testing.assert_allclose(got, stored[f"{name}.control"], atol=1e-6)


def test_localization_reproduces_the_stored_track(stored):
    # the C library's sin/cos variants move the estimate by ~1e-10 m
    np.testing.assert_allclose(S.localization_stage(stored), stored["localization"], atol=1e-6)
