"""Top views of scenarios: objects, terrain shading, ground-truth sight regions,
start, goal, and optionally trajectories (plotting layer)."""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle, Polygon

from encomp._io import atomic_path
from encomp.grid import GridSpec

__all__ = ["draw_scenario", "save_scenario_figure"]

_COLORS = {"building": "#6b6b6b", "box": "#8c7b6b", "wall": "#4a4a4a", "bush": "#3f8f3f", "rock": "#9a9a8a"}


def _rect(o):
    lx, ly, _ = o.size
    c, s = math.cos(math.radians(o.yaw_deg)), math.sin(math.radians(o.yaw_deg))
    pts = np.array([[-lx / 2, -ly / 2], [lx / 2, -ly / 2], [lx / 2, ly / 2], [-lx / 2, ly / 2]])
    return pts @ np.array([[c, s], [-s, c]]) + np.asarray(o.center)


def draw_scenario(ax, sim, grid: GridSpec | None = None, sight: np.ndarray | None = None, trajectories=None,
                  show_route: bool = True, title: str | None = None, seen_any=None):
    """Draw ``sim``'s scenario on ``ax``. ``sight``: ``(M,)+grid.shape`` bool or None to compute
    (the sight at t = 0, red). ``seen_any``: ``(grid, mask)``, cells some threat sees at some
    time (e.g. :func:`encomp.sim.families.seen_at_any_time`), drawn orange where not red.
    ``trajectories``: list of ``(label, (N,2) xy, color)`` (optionally with a 4th item: exposed mask).
    Threats are labelled with their eye height when it is above 3 m, patrols with their speed."""
    scn = sim.scenario
    x0, y0, x1, y1 = scn.bounds_m
    if grid is None:
        grid = GridSpec.from_bounds(x0, y0, x1, y1, 1.0)
    X, Y = grid.cell_centers()
    z = sim.world.terrain_height(np.stack([X, Y], -1))
    if np.ptp(z) > 1e-6:
        gx, gy = np.gradient(z, grid.resolution_m)
        shade = np.clip(0.5 + 0.5 * (-gx - gy) / np.sqrt(1 + gx * gx + gy * gy), 0, 1)
        ax.imshow(shade.T, origin="lower", extent=grid.extent_m, cmap="gray", alpha=0.35, vmin=0, vmax=1)
        cs = ax.contour(X, Y, z, levels=8, colors="#8a6d3b", linewidths=0.5, alpha=0.6)
        ax.clabel(cs, fontsize=5, fmt="%.0f m")
    if sight is None:
        sight = sim.sight_map(grid)
    if seen_any is not None:
        g2, m2 = seen_any
        ax.imshow(np.ma.masked_where(~m2.T, m2.T.astype(float)), origin="lower", extent=g2.extent_m,
                  cmap="Oranges", alpha=0.3, vmin=0, vmax=1.5)
    if len(sight):
        union = np.any(sight, axis=0).astype(float)
        ax.imshow(np.ma.masked_where(union.T == 0, union.T), origin="lower", extent=grid.extent_m,
                  cmap="Reds", alpha=0.35, vmin=0, vmax=1.5)
    for o in scn.objects:
        if o.is_box:
            ax.add_patch(Polygon(_rect(o), closed=True, fc=_COLORS[o.kind], ec="k", lw=0.4, zorder=3))
        elif o.kind == "tree":
            ax.add_patch(Circle(o.center, o.canopy_radius_m, fc="#2e7d32", ec="none", alpha=0.3, zorder=2))
            ax.add_patch(Circle(o.center, max(o.trunk_radius_m, 0.25), fc="#5d4037", ec="none", zorder=3))
        else:
            ax.add_patch(Circle(o.center, o.radius_m, fc=_COLORS[o.kind], ec="k", lw=0.3, zorder=3))
    xy, hd, _ = sim.threat_states(0.0)
    for k, th in enumerate(scn.threats):
        if not th.is_static:
            wp = np.vstack([th.waypoints, th.waypoints[:1]])
            ax.plot(wp[:, 0], wp[:, 1], "r:", lw=1, zorder=4)
        ax.plot(*xy[k], marker="*", color="red", ms=12, mec="k", zorder=6)
        ax.add_patch(Circle(xy[k], th.range_m, fill=False, ec="red", ls="--", lw=0.6, alpha=0.6, zorder=4))
        if th.fov_deg < 360:
            for a in (hd[k] - math.radians(th.fov_deg) / 2, hd[k] + math.radians(th.fov_deg) / 2):
                ax.plot([xy[k][0], xy[k][0] + 8 * math.cos(a)], [xy[k][1], xy[k][1] + 8 * math.sin(a)], "r-", lw=0.8, zorder=5)
        label = f"T{k}" + (f" {th.eye_height_m:.1f} m up" if th.eye_height_m > 3.0 else "") + \
            ("" if th.is_static else f" {th.speed_mps:.1f} m/s")
        ax.annotate(label, xy[k], xytext=(4, 4), textcoords="offset points", color="darkred", fontsize=8, zorder=6)
    if show_route and scn.covert_route:
        r = np.vstack([scn.start.xy, scn.covert_route, scn.goal_xy])
        ax.plot(r[:, 0], r[:, 1], color="#1565c0", ls="--", lw=1.0, alpha=0.8, label="reference covert route", zorder=5)
    for item in trajectories or []:
        label, txy, color = item[:3]
        txy = np.asarray(txy)
        ax.plot(txy[:, 0], txy[:, 1], color=color, lw=1.8, label=label, zorder=7)
        if len(item) > 3 and item[3] is not None:
            m = np.asarray(item[3], dtype=bool)
            ax.scatter(txy[m, 0], txy[m, 1], s=6, color="red", zorder=8)
    ax.plot(*scn.start.xy, "o", color="#1565c0", ms=9, mec="k", zorder=8, label="start")
    ax.plot(*scn.goal_xy, "X", color="#f9a825", ms=11, mec="k", zorder=8, label="goal")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(title or (f"{scn.name}: red = ground-truth sight at robot height" if seen_any is None else
                           f"{scn.name}: red = true sight at t = 0, orange = at some time"))
    ax.legend(loc="upper right", fontsize=6, framealpha=0.8)
    return ax


def save_scenario_figure(sim, path: str | Path, trajectories=None, title: str | None = None, dpi: int = 130,
                         seen_any=None) -> Path:
    """Write a top view of ``sim``'s scenario to ``path`` (PNG); ``seen_any`` as :func:`draw_scenario`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7.5, 7.5))
    draw_scenario(ax, sim, trajectories=trajectories, title=title, seen_any=seen_any)
    fig.tight_layout()
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi)
    finally:
        plt.close(fig)
    return path
