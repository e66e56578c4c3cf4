"""Evaluation figures: trajectories of every planner over the truth sight map, and
metric bar charts with 95 % intervals (plotting layer)."""
from __future__ import annotations

import contextlib
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from encomp._io import atomic_path

__all__ = ["write_eval_plots"]

_PALETTE = ["#1565c0", "#c62828", "#2e7d32", "#6a1b9a", "#ef6c00", "#00838f", "#4e342e", "#000000"]


def _save(fig, path: Path) -> None:
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=120)
    finally:
        plt.close(fig)


def write_eval_plots(out_dir: Path, rows: list[dict], summary: dict) -> list[Path]:
    from encomp.errors import EncompError, InputError
    from encomp.evaluation.log import load_run_log
    from encomp.plots.scenario import draw_scenario
    from encomp.sim import Simulator, load_scenario

    pdir = Path(out_dir) / "plots"
    pdir.mkdir(parents=True, exist_ok=True)
    written = []
    planners = sorted({r["planner"] for r in rows})
    colors = {p: _PALETTE[i % len(_PALETTE)] for i, p in enumerate(planners)}
    for scn_name, by_p in summary.items():
        # trajectories: the lowest seed with a log, per planner
        trajs, scn = [], None
        for p in planners:
            rs = sorted((r for r in rows if r["scenario"] == scn_name and r["planner"] == p and r.get("log")),
                        key=lambda r: r["seed"])
            if rs and Path(rs[0]["log"]).exists():
                lg = load_run_log(rs[0]["log"])
                trajs.append((f"{p} (seed {rs[0]['seed']})", lg["pose"][:, :2], colors[p], lg["exposed"]))
                if scn is None:
                    with contextlib.suppress(InputError):
                        scn = lg.scenario()  # the scenario the run had (also one from a file elsewhere)
        if scn is None:
            with contextlib.suppress(EncompError):
                scn = load_scenario(scn_name)
        sim = Simulator(scn) if scn is not None else None
        if sim is not None:
            fig, ax = plt.subplots(figsize=(7.5, 7.5))
            draw_scenario(ax, sim, trajectories=trajs, show_route=False,
                          title=f"{scn_name}: trajectories (red dots: exposed steps)" if trajs else
                          f"{scn_name}: no run logs (evaluated with --no-logs), threat map only")
            fig.tight_layout()
            path = pdir / f"{scn_name}_trajectories.png"
            _save(fig, path)
            written.append(path)
        keys = [("success_pct", "success %"), ("exposure_pct", "threat exposure %"), ("cover_pct", "cover utilization %"),
                ("time_s", "navigation time s"), ("length_m", "trajectory length m")]
        fig, axes = plt.subplots(1, len(keys), figsize=(3.2 * len(keys), 3.4))
        ps = [p for p in planners if p in by_p]
        for ax, (k, label) in zip(axes, keys):
            m = [by_p[p][k]["mean"] if by_p[p][k]["mean"] is not None else np.nan for p in ps]
            lo = [by_p[p][k]["lo"] if by_p[p][k].get("lo") is not None else np.nan for p in ps]
            hi = [by_p[p][k]["hi"] if by_p[p][k].get("hi") is not None else np.nan for p in ps]
            err = np.array([np.subtract(m, lo), np.subtract(hi, m)])
            err = np.where(np.isfinite(err), err, 0)
            ax.bar(range(len(ps)), m, yerr=err, color=[colors[p] for p in ps], capsize=3)
            ax.set_xticks(range(len(ps)), ps, rotation=35, ha="right", fontsize=7)
            ax.set_title(label, fontsize=9)
        fig.suptitle(f"{scn_name}: means with 95 % intervals", fontsize=10)
        fig.tight_layout()
        path = pdir / f"{scn_name}_metrics.png"
        _save(fig, path)
        written.append(path)
    return written
