"""Planner comparison figure (the paper's trajectory figure; plotting layer).

Left: the φ map the planners minimised, obstacles, every ``encomp`` candidate
(thin) and each planner's chosen path. Right (with a simulator): the scenario's
top view with the true sight regions and the same paths.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from encomp._io import atomic_path

__all__ = ["PLANNER_COLORS", "draw_phi_paths", "save_plan_figure"]

PLANNER_COLORS = {"shortest": "#d62728", "cover-only": "#ff7f0e", "phi-grid": "#1f77b4", "encomp": "#2ca02c"}


def draw_phi_paths(ax, maps, runs: dict, start_xy, goal_xy, title: str | None = None):
    """φ map (or zeros), obstacles, candidates of ``encomp`` and each run's path on ``ax``."""
    grid = maps.grid
    phi = maps.get("phi")
    if phi is not None:
        im = ax.imshow(np.asarray(phi).T, origin="lower", extent=grid.extent_m, cmap="magma", vmin=0,
                       vmax=max(1e-9, float(np.nanmax(phi))), alpha=0.85)
        plt.colorbar(im, ax=ax, fraction=0.046, pad=0.02, label="φ")
    trav = maps.get("traversable")
    if trav is not None:
        obst = np.asarray(trav) < 0.5
        from matplotlib.colors import ListedColormap

        ax.imshow(np.ma.masked_where(~obst.T, obst.T.astype(float)), origin="lower", extent=grid.extent_m,
                  cmap=ListedColormap(["#5b7fb0"]), vmin=0, vmax=1, alpha=1.0)
    for name, r in runs.items():
        color = PLANNER_COLORS.get(name, None)
        if name == "encomp":
            for c in r.candidates:
                c = np.asarray(c)
                ax.plot(c[:, 0], c[:, 1], color="#7fff7f", lw=0.6, alpha=0.7, zorder=4)
        if len(r.path_m):
            label = f"{name}: {r.length_m:.0f} m, exposure {r.exposure_pct:.0f}%"
            ax.plot(r.path_m[:, 0], r.path_m[:, 1], color=color, lw=2.0, label=label, zorder=6)
    ax.plot(*start_xy, "o", color="#1565c0", ms=8, mec="k", zorder=8)
    ax.plot(*goal_xy, "X", color="#f9a825", ms=10, mec="k", zorder=8)
    ax.set_xlim(grid.x_min_m, grid.x_max_m)
    ax.set_ylim(grid.y_min_m, grid.y_max_m)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper left", fontsize=6, framealpha=0.8)
    if title:
        ax.set_title(title, fontsize=9)


def save_plan_figure(comparison, out_path, sim=None) -> Path:
    """Write the comparison figure (PNG, atomically). ``sim`` adds the top-view panel."""
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    ncols = 2 if sim is not None else 1
    fig, axes = plt.subplots(1, ncols, figsize=(7 * ncols, 6.5), squeeze=False)
    sc = comparison
    start = next(iter(sc.runs.values())).path_m[0] if sc.runs and len(next(iter(sc.runs.values())).path_m) else None
    s_xy = sim.scenario.start.xy if sim is not None else start
    g_xy = sim.scenario.goal_xy if sim is not None else None
    draw_phi_paths(axes[0, 0], sc.maps, sc.runs, s_xy, g_xy,
                   title=f"{sc.scenario}: φ (obstacles blue), encomp candidates (light green), chosen paths")
    if sim is not None:
        from encomp.plots.scenario import draw_scenario

        trajs = [(n, r.path_m, PLANNER_COLORS.get(n, "k")) for n, r in sc.runs.items() if len(r.path_m)]
        draw_scenario(axes[0, 1], sim, grid=sc.maps.grid, trajectories=trajs, show_route=False,
                      title=f"{sc.scenario}: true sight regions (red) and paths")
        axes[0, 1].legend(loc="upper left", fontsize=6, framealpha=0.8)
    fig.tight_layout()
    try:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, dpi=130)
    finally:
        plt.close(fig)
    return out
