"""Regenerate tests/golden/urban_phi_grid_8s.json (run from the repository root):
python tests/golden/make_golden.py — only after a deliberate behaviour change."""
import json
from pathlib import Path

import numpy as np

from encomp.evaluation import run_episode
from encomp.navigator import Navigator
from encomp.sim import load_scenario


def golden_run():
    rec = run_episode(load_scenario("urban"), Navigator(planner="phi-grid"), seed=3, max_time_s=8.0, scan_every=2)
    a = rec.arrays()
    return {"final_pose": a["pose"][-1].tolist(), "n_steps": int(len(a["t_s"])),
            "exposed_steps": int(a["exposed"].sum()), "length_m": rec.metrics.length_m,
            "cmd_sum": a["cmd"].sum(axis=0).tolist(), "error": rec.error}


if __name__ == "__main__":
    out = Path(__file__).with_name("urban_phi_grid_8s.json")
    out.write_text(json.dumps(golden_run(), indent=2))
    print(out.read_text())
