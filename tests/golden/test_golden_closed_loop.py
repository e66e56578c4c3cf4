"""Stored closed-loop runs: the whole loop — simulator, perception, ATAVE, planner (grid
and OMPL-roadmap candidates with the critic), MPC — must reproduce them for the same seed
(``make_golden.RUNS``)."""
import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from make_golden import RUNS, golden_run  # noqa: E402  (same folder)


@pytest.mark.parametrize("stem", sorted(RUNS))
def test_closed_loop_reproduces_the_golden_run(stem):
    golden = json.loads(Path(__file__).with_name(f"{stem}.json").read_text())
    got = golden_run(stem)
    assert got["error"] is None and got["n_steps"] == golden["n_steps"]
    assert got["exposed_steps"] == golden["exposed_steps"]
    np.testing.assert_allclose(got["final_pose"], golden["final_pose"], atol=1e-3)
    assert got["length_m"] == pytest.approx(golden["length_m"], abs=1e-3)
    np.testing.assert_allclose(got["cmd_sum"], golden["cmd_sum"], atol=1e-2)
