"""encomp.plan: one decision from ready maps; typed Plan; statuses; bad input."""
from __future__ import annotations

import doctest

import numpy as np
import pytest

import encomp
from encomp.errors import ConfigError, InputError
from encomp.grid import GridSpec
from encomp.maps import MultiMap
from encomp.pipeline import Command, Limits, Plan, PlanConfig
from planners import PlanStatus, registry
from planners.candidates import CandidateConfig
from planners.registry import PlannerConfig

G = GridSpec(0.0, 0.0, 0.5, (80, 80))
X, Y = G.cell_centers()
CFG = PlanConfig(planner_config=PlannerConfig(candidates=CandidateConfig(k=6, roadmap_nodes=500, time_budget_s=5.0)))


def _maps(phi=None):
    trav = np.ones(G.shape)
    trav[30:34, 10:40] = 0.0  # a wall x 15..17, y 5..20
    return MultiMap(G, {"traversable": trav, "phi": (Y > 15.0).astype(float) if phi is None else phi,
                        "height": np.where(trav == 0, 2.0, 0.0)})


def test_docstring_example_runs():
    import encomp.pipeline as mod

    r = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert r.attempted > 0 and r.failed == 0


def test_plan_returns_a_typed_plan():
    p = encomp.plan(_maps(), encomp.Pose2(2.0, 10.0, 0.0), (38.0, 10.0), config=CFG)
    assert isinstance(p, Plan) and p.status is PlanStatus.OK and p.ok and p.planner == "encomp"
    assert np.allclose(p.path_m[0], (2.0, 10.0)) and np.allclose(p.path_m[-1], (38.0, 10.0))
    assert len(p.candidates) == len(p.scores) >= 2 and 0 <= p.chosen < len(p.candidates)
    assert isinstance(p.command, Command) and isinstance(p.limits, Limits)
    assert 0 < p.limits.v_max_mps <= 2.0 and 0 < p.limits.omega_max_radps <= 1.5
    assert abs(p.command.v_mps) <= p.limits.v_max_mps + 1e-9
    assert abs(p.command.omega_radps) <= p.limits.omega_max_radps + 1e-9
    assert p.phi.shape == G.shape
    for k in ("maps", "atave", "planning", "control", "total"):
        assert p.timings_ms[k] >= 0


def test_limits_drop_under_threat():
    calm = encomp.plan(_maps(np.zeros(G.shape)), encomp.Pose2(2.0, 10.0), (38.0, 10.0), config=CFG)
    hot = encomp.plan(_maps(np.ones(G.shape)), encomp.Pose2(2.0, 10.0), (38.0, 10.0), config=CFG)
    assert hot.limits.threat_level > calm.limits.threat_level
    assert hot.limits.v_max_mps < calm.limits.v_max_mps


def test_warm_planner_instance_and_other_planners():
    pl = registry.get("encomp", CFG.planner_config)
    a = encomp.plan(_maps(), encomp.Pose2(2.0, 10.0), (38.0, 10.0), planner=pl, config=CFG)
    b = encomp.plan(_maps(), encomp.Pose2(3.0, 10.0), (38.0, 12.0), planner=pl, config=CFG)
    assert a.ok and b.ok and b.timings_ms["planning"] >= 0
    assert pl.generator.roadmap is not None
    for name in ("shortest", "phi-grid"):
        assert encomp.plan(_maps(), encomp.Pose2(2.0, 10.0), (38.0, 10.0), planner=name, config=CFG).ok


def test_statuses_not_exceptions():
    m = _maps()
    p = encomp.plan(m, encomp.Pose2(2.0, 10.0), (50.0, 10.0), config=CFG)
    assert p.status is PlanStatus.GOAL_OUTSIDE_MAP and not p.ok
    assert p.command.v_mps == 0.0 and p.command.omega_radps == 0.0 and p.path_m.shape == (0, 2)
    p = encomp.plan(m, encomp.Pose2(2.0, 10.0), (38.0, 10.0), config=CFG, time_budget_s=0.0)
    assert p.status is PlanStatus.NO_CANDIDATES_IN_BUDGET
    p = encomp.plan(m, encomp.Pose2(2.0, 10.0), (16.0, 10.0), config=CFG)  # goal inside the wall
    assert p.status is PlanStatus.OK_SNAPPED


def test_bad_input():
    with pytest.raises(InputError, match="pose"):
        encomp.plan(_maps(), "here", (38.0, 10.0))
    with pytest.raises(InputError, match="maps"):
        encomp.plan(None, encomp.Pose2(2.0, 10.0), (38.0, 10.0))
    with pytest.raises(ConfigError, match="v_threat_ratio"):
        PlanConfig(v_threat_ratio=2.0)
    with pytest.raises(ConfigError):
        encomp.plan(_maps(), encomp.Pose2(2.0, 10.0), (38.0, 10.0), config="fast")


def test_plan_computes_phi_with_atave_from_a_belief():
    pytest.importorskip("encomp.atave", reason="ATAVE stage not installed in this build")
    m = _maps()
    base = MultiMap(G, {k: v for k, v in m.layers.items() if k != "phi"})
    belief = np.zeros(G.shape)
    belief[40, 70] = 0.9  # a likely threat at (20.25, 35.25)
    p = encomp.plan(base, encomp.Pose2(2.0, 10.0), (38.0, 10.0), belief_p=belief, config=CFG)
    assert p.ok and "phi" in p.maps and p.phi.shape == G.shape
    assert np.nanmax(p.phi) > 0 and p.timings_ms["atave"] > 0
    with pytest.raises(InputError, match="phi"):
        registry.get("phi-grid").plan(base, encomp.Pose2(2.0, 10.0), (38.0, 10.0))
