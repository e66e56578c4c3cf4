"""Stored closed-loop outcomes: the whole loop (simulator, localization, perception,
ATAVE, planner with the critic, MPC) must reach them for the same seed.

A closed loop is chaotic: on another CPU or C library the same seed drives a route
that differs by centimetres within seconds and by up to a metre after 12 s (measured:
the stored 12 s forest run ended 1.1 m away on an AMD EPYC; with the C library's FMA
variants of ``sin``/``exp`` switched off, the whole urban mission's length moved
115.1 → 114.2 m). So these tests assert outcome bands, and the per-stage goldens
(``test_golden_stages.py``) pin each stage to 1e-6.
"""
import json
import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from make_golden import RUNS, golden_run  # noqa: E402  (same folder)

#: a short run: its end within this distance of the stored end, m
END_BAND_M = 2.5
#: relative band on the distance driven and, for whole missions, on the time to the goal
LENGTH_BAND = 0.08
TIME_BAND = 0.10
#: exposure of a whole mission may exceed the stored one by at most this, percentage points
EXPOSURE_BAND_PTS = 1.0


@pytest.mark.parametrize("stem", sorted(RUNS))
def test_closed_loop_reaches_the_stored_outcome(stem):
    golden = json.loads(Path(__file__).with_name(f"{stem}.json").read_text())
    got = golden_run(stem)
    assert got["error"] is None, got["error"]
    assert not got["collided"] and not got["detected"]
    assert got["length_m"] == pytest.approx(golden["length_m"], rel=LENGTH_BAND)
    if RUNS[stem][3] is None:  # a whole mission
        assert got["success"] and golden["success"]
        assert got["time_s"] == pytest.approx(golden["time_s"], rel=TIME_BAND)
        assert got["exposure_pct"] <= golden["exposure_pct"] + EXPOSURE_BAND_PTS
    else:
        assert got["exposed_steps"] == golden["exposed_steps"] == 0
        assert got["n_steps"] == golden["n_steps"]
        end = math.dist(got["final_pose"][:2], golden["final_pose"][:2])
        assert end <= END_BAND_M, f"ended {end:.2f} m from the stored end"
        assert got["goal_dist_m"] == pytest.approx(golden["goal_dist_m"], abs=END_BAND_M)
