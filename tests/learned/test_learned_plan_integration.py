"""The shipped critic ranks encomp.plan's candidates (ranker=critic)."""
import numpy as np
import pytest

import encomp
from encomp.grid import GridSpec
from encomp.maps import MultiMap

planners = pytest.importorskip("planners.candidates")


@pytest.mark.slow
def test_plan_ranks_with_the_default_critic():
    from learned import load_default_critic
    from planners.candidates import CandidateConfig
    from planners.registry import PlannerConfig, get

    G = GridSpec(0.0, 0.0, 0.5, (80, 80))
    X, Y = G.cell_centers()
    trav = np.ones(G.shape)
    trav[30:34, 10:40] = 0.0
    maps = MultiMap(G, {"traversable": trav, "phi": (Y > 15.0).astype(float), "height": np.where(trav == 0, 2.0, 0.0),
                        "cover": np.where(trav == 0, 1.0, 0.0)})
    planner = get("encomp", PlannerConfig(candidates=CandidateConfig(k=6, roadmap_nodes=500, time_budget_s=5.0)))
    critic = load_default_critic()
    p = encomp.plan(maps, encomp.Pose2(2.0, 10.0, 0.0), (38.0, 10.0), planner=planner, ranker=critic)
    assert p.ok and p.ranked_by == "critic" and len(p.candidates) >= 2
    # the scores are the critic's conservative values (min of the twin Qs) of the candidates
    cs = critic.observe(p.maps, encomp.Pose2(2.0, 10.0, 0.0), np.array([38.0, 10.0]))
    q = np.asarray(critic.rank(cs, [c.points_m for c in p.candidates]).q_min, dtype=np.float64)
    np.testing.assert_allclose(p.scores, q, rtol=1e-5, atol=1e-6)
    assert p.chosen == int(np.argmax(q))
