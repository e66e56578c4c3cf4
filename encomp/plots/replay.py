"""Replay figures of a run log: an animation (GIF) and a summary figure (plotting layer)."""
from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter

from encomp._io import atomic_path

__all__ = ["render_replay", "render_summary"]


def render_summary(log, path: str | Path, scenario=None) -> Path:
    """A summary figure of a run log (:class:`~encomp.evaluation.log.RunLog`): the
    trajectory over the truth sight map, and exposure, cover clearance and speed over time.
    ``scenario``: the run's :class:`~encomp.sim.Scenario` (default: the one the log
    carries, :meth:`RunLog.scenario`, which raises ``InputError`` when it has none)."""
    from encomp.plots.scenario import draw_scenario
    from encomp.sim import Simulator

    path = Path(path)
    sim = Simulator(scenario if scenario is not None else log.scenario())
    pose, t, exposed = log["pose"], log["t_s"], log["exposed"]
    m = log.meta.get("metrics") or {}

    fig, axes = plt.subplots(1, 2, figsize=(13, 6), gridspec_kw={"width_ratios": [1.2, 1]})
    draw_scenario(axes[0], sim, trajectories=[(log.meta["policy"], pose[:, :2], "black", exposed)], show_route=False,
                  title=f"{log.meta['scenario']} / {log.meta['policy']} / seed {log.meta['seed']}")
    if np.isfinite(log["est_pose"]).any():
        axes[0].plot(log["est_pose"][:, 0], log["est_pose"][:, 1], "c--", lw=1, label="estimate", zorder=7)
    ax = axes[1]
    ax.plot(t, exposed.astype(float), "r-", lw=1, label="exposed (truth)")
    ax.plot(t, np.minimum(log["cover_clearance"], 10) / 10, "g-", lw=1, label="cover clearance / 10 m")
    ax.plot(t, log["cmd"][:, 0] / 2.0, "b-", lw=1, label="v command / 2 m/s")
    ax.set_xlabel("t (s)")
    ax.set_ylim(-0.05, 1.1)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title(f"success {m.get('success')}, exposure {m.get('exposure_pct', float('nan')):.1f} %, "
                 f"cover {m.get('cover_pct', float('nan')):.1f} %", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def render_replay(log, out_dir: str | Path, fps: int = 10, stride: int = 5, max_frames: int = 300,
                  scenario=None) -> dict[str, Path]:
    """Write ``replay.gif`` and ``summary.png`` for ``log`` into ``out_dir``; ``scenario``
    as in :func:`render_summary`."""
    from encomp.plots.scenario import draw_scenario
    from encomp.sim import Simulator

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if scenario is None:
        scenario = log.scenario()
    summary = render_summary(log, out / "summary.png", scenario=scenario)
    sim = Simulator(scenario)
    pose, t, exposed = log["pose"], log["t_s"], log["exposed"]

    frames = list(range(0, len(t), max(stride, 1)))[:max_frames]
    fig, ax = plt.subplots(figsize=(6, 6))
    draw_scenario(ax, sim, show_route=False)
    (trail,) = ax.plot([], [], "k-", lw=1.5, zorder=9)
    (robot,) = ax.plot([], [], "o", ms=7, zorder=10)
    (plan_line,) = ax.plot([], [], "-", color="#1565c0", lw=2, zorder=9)
    cand_lines = [ax.plot([], [], "-", color="0.5", lw=0.6, zorder=8)[0] for _ in range(16)]
    txt = ax.text(0.02, 0.02, "", transform=ax.transAxes, fontsize=8, zorder=11,
                  bbox=dict(fc="white", alpha=0.8, ec="none"))
    plan_t = log["plan_t"]

    def update(k):
        trail.set_data(pose[: k + 1, 0], pose[: k + 1, 1])
        robot.set_data([pose[k, 0]], [pose[k, 1]])
        robot.set_color("red" if exposed[k] else "#1565c0")
        p = int(np.searchsorted(plan_t, t[k], side="right")) - 1 if len(plan_t) else -1
        if p >= 0:
            c = log.chosen(p)
            plan_line.set_data(c[:, 0], c[:, 1])
            cands = log.candidates(p)
            for i, ln in enumerate(cand_lines):
                if i < len(cands):
                    ln.set_data(cands[i][:, 0], cands[i][:, 1])
                else:
                    ln.set_data([], [])
        txt.set_text(f"t = {t[k]:.1f} s   {'EXPOSED' if exposed[k] else 'hidden'}")
        return [trail, robot, plan_line, txt, *cand_lines]

    anim = FuncAnimation(fig, update, frames=frames, blit=False)
    gif = out / "replay.gif"
    try:
        with atomic_path(gif) as tmp:
            anim.save(tmp, writer=PillowWriter(fps=fps))
    finally:
        plt.close(fig)
    return {"gif": gif, "summary": summary}
