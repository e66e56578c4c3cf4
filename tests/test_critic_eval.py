"""encomp.critic_eval: the path tracker and the statistics (the rollouts themselves are an experiment)."""
import math

import numpy as np
import pytest

from encomp.critic_eval import RecordingRanker, pursuit, summarize
from encomp.geometry import Pose2


def test_pursuit_steers_toward_the_path_ahead():
    path = np.array([[0.0, 0.0], [10.0, 0.0]])
    v, w = pursuit(path, Pose2(2.0, 0.0, 0.0), 1.0)
    assert v == pytest.approx(1.0) and w == pytest.approx(0.0)
    v, w = pursuit(path, Pose2(2.0, 1.0, 0.0), 1.0)  # left of the path: turn right
    assert w < 0 and 0 < v < 1.0
    v, w = pursuit(path, Pose2(2.0, 0.0, math.pi), 1.0)  # facing backwards: turn on the spot
    assert v == 0.0 and abs(w) == pytest.approx(1.5)


def test_recording_ranker_ranks_by_cost():
    class C:
        def __init__(self, cost):
            self.cost = cost

    r = RecordingRanker()
    s = r.rank("state", [C(3.0), C(1.0), C(2.0)])
    assert int(np.argmax(s)) == 1 and r.state == "state" and len(r.candidates) == 3


def test_summary_intervals_and_paired_differences():
    rows = []
    for seed in range(4):
        rows.append(dict(scenario="urban", seed=seed, selector="phi", exposure=0.5, success=seed < 2, reached=True,
                         detected=seed >= 2, collided=False, same_as_phi=True))
        rows.append(dict(scenario="urban", seed=seed, selector="critic", exposure=0.25, success=True, reached=True,
                         detected=False, collided=False, same_as_phi=False))
    s = summarize(rows)
    assert s["all"]["phi"]["exposure_mean_ci95"] == [0.5, 0.5, 0.5]
    assert s["all"]["phi"]["success_rate_ci95"][0] == 0.5
    lo, hi = s["all"]["phi"]["success_rate_ci95"][1:]
    assert 0.0 < lo < 0.5 < hi < 1.0  # Wilson
    assert s["all"]["critic"]["exposure_minus_phi_ci95"][0] == pytest.approx(-0.25)
    assert s["all"]["critic"]["success_minus_phi_ci95"][0] == pytest.approx(0.5)
    assert set(s) == {"all", "urban"}
