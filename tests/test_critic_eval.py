"""encomp.evaluation.critic: the recording ranker and the statistics (the rollouts themselves are an experiment)."""

import numpy as np
import pytest

from encomp.evaluation.critic import RecordingRanker, summarize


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
