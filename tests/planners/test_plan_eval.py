"""Planner comparison on a shipped scenario (ground truth from the simulator) and the CLI."""
from __future__ import annotations

import json

import numpy as np
import pytest

from encomp.cli import main
from encomp.evaluation.planners import compare_planners, truth_maps
from planners.candidates import CandidateConfig
from planners.registry import PlannerConfig


@pytest.fixture(scope="module")
def mixed():
    from encomp.sim import Simulator, load_scenario

    sim = Simulator(load_scenario("mixed"), seed=0)
    return sim, truth_maps(sim, resolution_m=1.0)


def test_truth_maps_layers(mixed):
    sim, m = mixed
    for name in ("height", "traversable", "cover", "shelter", "phi"):
        assert name in m and m[name].shape == m.grid.shape
    assert set(np.unique(m["traversable"])) <= {0.0, 1.0}
    assert 0 < (m["traversable"] == 0).mean() < 0.5
    assert np.all((m["phi"] == 0) | (m["phi"] == 1)) and 0 < m["phi"].mean() < 1
    # the robot's start is free, and the truth agrees with World.collides there
    s = m.grid.world_to_cell(sim.scenario.start.xy)
    assert m["traversable"][s[0], s[1]] == 1.0


def test_phi_planners_have_lower_true_exposure_than_shortest(mixed):
    sim, m = mixed
    # a budget that never binds: the figures must not depend on the machine's load
    cfg = PlannerConfig(candidates=CandidateConfig(time_budget_s=5.0))
    c = compare_planners(sim.scenario, ("shortest", "phi-grid", "encomp"), maps=m, sim=sim, repeats=1, config=cfg)
    for r in c.runs.values():
        assert r.status == "ok" and r.collision_free
    ex = {n: r.exposure_pct for n, r in c.runs.items()}
    assert ex["phi-grid"] < ex["shortest"] and ex["encomp"] < ex["shortest"]
    assert c.encomp_valid >= 12 and c.encomp_best_over_phi_grid <= 1.05


def test_cli_plan_writes_figure_and_json(tmp_path):
    rc = main(["plan", "mixed", "--planners", "shortest,encomp", "--out", str(tmp_path), "--resolution", "2.0"])
    assert rc == 0
    assert (tmp_path / "mixed_plan.png").stat().st_size > 10_000
    js = json.loads((tmp_path / "mixed_plan.json").read_text())
    assert set(js["planners"]) == {"shortest", "encomp"}
    e = js["planners"]["encomp"]
    assert e["status"] in ("ok", "ok_snapped") and len(e["path_m"]) >= 2 and e["n_candidates"] == len(e["candidates_m"])


def test_cli_plan_bad_input(tmp_path, capsys):
    assert main(["plan", "mixed", "--planners", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown planner 'nope'" in capsys.readouterr().err
    assert main(["plan", "mixed", "--resolution", "0", "--out", str(tmp_path)]) == 2


def test_cli_plan_with_atave_phi(tmp_path):
    pytest.importorskip("encomp.atave", reason="ATAVE stage not installed in this build")
    rc = main(["plan", "mixed", "--planners", "shortest,phi-grid", "--phi", "atave", "--out", str(tmp_path),
               "--resolution", "1.0"])
    assert rc == 0
    js = json.loads((tmp_path / "mixed_plan.json").read_text())
    assert "ATAVE" in js["maps"]
    p = js["planners"]
    assert p["phi-grid"]["exposure_pct"] < p["shortest"]["exposure_pct"]
