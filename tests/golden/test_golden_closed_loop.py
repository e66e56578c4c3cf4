"""A stored closed-loop run (urban, phi-grid, seed 3, 8 s): the whole loop — simulator,
perception, ATAVE, grid planner, MPC — must reproduce it. phi-grid is used because its
result does not depend on a wall-clock budget (the OMPL candidates' does)."""
import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from make_golden import golden_run  # noqa: E402  (same folder)

GOLDEN = json.loads(Path(__file__).with_name("urban_phi_grid_8s.json").read_text())


def test_closed_loop_reproduces_the_golden_run():
    got = golden_run()
    assert got["error"] is None and got["n_steps"] == GOLDEN["n_steps"]
    assert got["exposed_steps"] == GOLDEN["exposed_steps"]
    np.testing.assert_allclose(got["final_pose"], GOLDEN["final_pose"], atol=1e-3)
    assert got["length_m"] == pytest.approx(GOLDEN["length_m"], abs=1e-3)
    np.testing.assert_allclose(got["cmd_sum"], GOLDEN["cmd_sum"], atol=1e-2)
