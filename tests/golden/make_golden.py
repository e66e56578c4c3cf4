"""Regenerate the stored closed-loop runs (run from the repository root):
``python tests/golden/make_golden.py`` — only after a deliberate behaviour change, and say
so in the commit message."""
import json
from pathlib import Path

import numpy as np

from encomp.evaluation import run_episode
from encomp.navigator import Navigator
from encomp.sim import load_scenario

#: file stem -> (scenario, planner, seed, seconds). ``encomp`` is reproducible since the
#: Navigator's candidate generation has no wall-clock cut by default.
RUNS = {
    "urban_phi_grid_8s": ("urban", "phi-grid", 3, 8.0),
    "forest_encomp_12s": ("forest", "encomp", 0, 12.0),
}


def golden_run(stem: str = "urban_phi_grid_8s"):
    scenario, planner, seed, seconds = RUNS[stem]
    rec = run_episode(load_scenario(scenario), Navigator(planner=planner), seed=seed, max_time_s=seconds, scan_every=2)
    a = rec.arrays()
    return {"final_pose": a["pose"][-1].tolist(), "n_steps": int(len(a["t_s"])),
            "exposed_steps": int(a["exposed"].sum()), "length_m": rec.metrics.length_m,
            "cmd_sum": a["cmd"].sum(axis=0).tolist(), "error": rec.error}


if __name__ == "__main__":
    for stem in RUNS:
        out = Path(__file__).with_name(f"{stem}.json")
        out.write_text(json.dumps(golden_run(stem), indent=2))
        print(out.name, out.read_text())
