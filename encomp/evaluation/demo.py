"""The demo run (top layer): the :class:`~encomp.Navigator` drives the robot to the
goal of a scenario in closed loop; the summary is measured on the simulator's
ground truth. :func:`run_straight_line` is the straight-line reference.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from encomp._io import write_atomic
from encomp.sim import Scenario, Simulator, load_scenario

__all__ = ["check_demo", "run_demo", "run_straight_line", "write_json_atomic"]


def write_json_atomic(path: Path, obj) -> None:
    """Write ``obj`` as indented JSON to ``path``, atomically."""
    write_atomic(path, json.dumps(obj, indent=2))


def _scenario(scenario: str | Path | Scenario) -> Scenario:
    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


def run_straight_line(scenario: str | Path | Scenario, seed: int | None = None, speed_mps: float = 1.0):
    """The straight-line reference on odometry (no map, no threat model) on ``scenario``
    (a bundled name, a scenario file or a :class:`~encomp.sim.Scenario`). Returns its
    ground-truth metrics, the true ``(N, 2)`` xy and the per-step exposure mask."""
    from encomp.evaluation import run_episode
    from encomp.evaluation.policies import StraightLinePolicy

    scn = _scenario(scenario)
    sim = Simulator(scn, seed=seed)
    rec = run_episode(scn, StraightLinePolicy(speed_mps), sim.seed, sim=sim, scan_every=10**9)
    return rec.metrics, np.asarray(rec.pose)[:, :2], np.asarray(rec.exposed, bool)


def check_demo(scenario: str | Path | Scenario, planner: str = "encomp", max_time_s: float | None = None,
               arg_names: dict[str, str] | None = None):
    """Check :func:`run_demo`'s arguments without running anything; returns the loaded scenario.

    ``arg_names`` maps argument names to the names the message shows (a command's options).

    Raises:
        InputError: a scenario that does not load (unknown name, malformed file), a planner
            that is not registered, a ``max_time_s`` that is not > 0; naming the argument.
    """
    import math

    from encomp._validate import check_names
    from encomp.errors import InputError
    from encomp.evaluation.checks import check_scenarios
    from planners.registry import names as planner_names

    arg = {"scenario": "scenario", "planner": "planner", "max_time_s": "max_time_s", **(arg_names or {})}
    check_names(arg["planner"], [planner], planner_names(), "planner")
    if max_time_s is not None and not (isinstance(max_time_s, (int, float)) and 0 < max_time_s < math.inf):
        raise InputError(f"{arg['max_time_s']} must be a finite number > 0, got {max_time_s!r}")
    if isinstance(scenario, Scenario):
        return scenario
    return check_scenarios(arg["scenario"], [scenario])[0]


def run_demo(scenario: str | Path | Scenario, out_dir: Path, seed: int | None = None, planner: str = "encomp",
             gif: bool = False, max_time_s: float | None = None) -> Path:
    """Run the Navigator with ``planner`` on ``scenario``; write ``top_view.png``,
    ``summary.json``, ``run.npz`` (replay log) and ``replay_summary.png`` (and
    ``replay.gif`` with ``gif``) into ``out_dir``. ``scenario``: a bundled name, a
    scenario file or a :class:`~encomp.sim.Scenario`; the log carries it, so
    ``encomp replay`` needs nothing else.

    Raises:
        InputError: see :func:`check_demo` (before ``out_dir`` is created)."""
    from encomp.evaluation import run_episode
    from encomp.evaluation.log import load_run_log, save_run_log
    from encomp.navigator import Navigator
    from encomp.plots.replay import render_replay
    from encomp.plots.scenario import save_scenario_figure

    scn = check_demo(scenario, planner, max_time_s)
    out_dir.mkdir(parents=True, exist_ok=True)
    sim = Simulator(scn, seed=seed)
    nav = Navigator(planner=planner)
    rec = run_episode(scn, nav, sim.seed, sim=sim, scan_every=2, max_time_s=max_time_s)
    m = rec.metrics
    xy = np.asarray(rec.pose)[:, :2]
    ex = np.asarray(rec.exposed, bool)
    straight, sxy, sex = run_straight_line(scn, seed)
    save_scenario_figure(Simulator(scn, seed=seed), out_dir / "top_view.png",
                         trajectories=[(f"Navigator ({planner})", xy, "black", ex), ("straight line", sxy, "#9e9e9e")],
                         title=f"{scn.name}: exposure {m.exposure_pct:.1f} % (straight line {straight.exposure_pct:.1f} %), "
                               f"{'success' if m.success else 'failure'}")
    save_run_log(rec, out_dir / "run.npz")
    summary = {"scenario": scn.name, "planner": planner, "seed": sim.seed, **m.as_dict(),
               "n_collisions": int(m.collided), "navigator_errors": nav.n_errors, "last_error": nav.last_error,
               "error": rec.error, "critic": "shipped CQL critic" if nav.critic is not None else "none (φ-cost ranking)",
               "stage_ms_median": {k: float(np.median(v)) for k, v in rec.stage_ms.items()},
               "straight_line": straight.as_dict()}
    write_json_atomic(out_dir / "summary.json", summary)
    files = render_replay(load_run_log(out_dir / "run.npz"), out_dir, stride=10) if gif else None
    if files is None:
        from encomp.plots.replay import render_summary

        render_summary(load_run_log(out_dir / "run.npz"), out_dir / "replay_summary.png")
    return out_dir
