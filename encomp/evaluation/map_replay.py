"""How much the navigation pose degrades the Navigator's fused map (evaluation layer).

The perception figures (:mod:`encomp.evaluation.perception`) fuse scans at their true
poses. The Navigator fuses each scan at its own navigation pose, so every pose error
moves that scan's returns: a yaw error of 3° puts a return 30 m away 1.6 m off, and a
2 m bush seen from several poses becomes a blocked streak several metres long.

:func:`replay_map` re-drives a closed-loop run from its log (:mod:`encomp.evaluation.log`):
a LiDAR scan at each logged true pose (every ``every``-th step, as the Navigator's
``perceive_every``), its sensor-frame points placed with the logged navigation pose
(``poses="estimate"``, exactly as :meth:`encomp.navigator.Navigator._perceive` does) or
with the true pose (``poses="truth"``), fused on the Navigator's map window, then scored
at ``t_s`` against the simulator's truth: falsely blocked free cells and traversable
cells inside solids (:func:`~encomp.evaluation.perception.trav_truth_masks`), cover
IoU over seen cells and false cover cells (:func:`World.footprint_mask`). The scans are
new draws (``default_rng(seed)``), not the run's own: same geometry, other noise.

``encomp map-replay RUN.npz --at 86 [--set SUB.FIELD=VALUE ...]``
prints both pose sources side by side.
"""
from __future__ import annotations


import numpy as np

from encomp.errors import InputError
from encomp.perception import PerceptionConfig

__all__ = ["replay_map"]


def replay_map(log, scenario, config: PerceptionConfig = PerceptionConfig(), poses: str = "estimate",
               t_s: float | None = None, every: int = 2, seed: int = 0) -> dict:
    """Fuse the logged drive's scans at the logged navigation poses (or the true ones) and score the map.

    Args:
        log: a :class:`~encomp.evaluation.log.RunLog` (``pose``, ``est_pose``, ``t_s``).
        scenario: the run's :class:`~encomp.sim.Scenario`.
        poses: ``"estimate"`` (the Navigator's view) or ``"truth"``.
        t_s: score the map fused up to this time, s (default: the whole run).
        every: fuse every N-th step's scan (the Navigator's ``perceive_every``).

    Returns:
        ``blocked_free`` / ``free_in_solid`` (cells), ``blocked_free_rate`` (share of known
        truly free cells), ``cover_iou``, ``false_cover_cells``, ``n_scans``, ``t_s``.

    Raises:
        InputError: unknown ``poses``, ``every`` < 1, or a log without estimated poses.
    """
    from encomp.evaluation.perception import trav_truth_masks
    from encomp.geometry import Pose2
    from encomp.navigation import MapConfig, mission_fused_map, registered_cloud
    from encomp.sim import Lidar, World

    if poses not in ("estimate", "truth"):
        raise InputError(f"poses must be 'estimate' or 'truth', got {poses!r}")
    if not isinstance(every, int) or every < 1:
        raise InputError(f"every must be an int >= 1, got {every!r}")
    t, true_p, est_p = np.asarray(log["t_s"]), np.asarray(log["pose"]), np.asarray(log["est_pose"])
    if poses == "estimate" and not np.isfinite(est_p[:, :2]).any():
        raise InputError("the run log holds no estimated poses (est_pose is NaN): use poses='truth'")
    t_end = float(t[-1]) if t_s is None else float(t_s)
    world, lidar, rng = World(scenario), Lidar(), np.random.default_rng(seed)
    goal = np.asarray(scenario.goal_xy, float)
    fused = mission_fused_map(MapConfig(perception=config), scenario.start.xy, goal)  # the Navigator's window
    n = 0
    for k in range(0, len(t), every):
        if t[k] > t_end + 1e-9:
            break
        src = est_p[k] if poses == "estimate" else true_p[k]
        if not np.all(np.isfinite(src)):
            continue
        scan = lidar.scan(world, Pose2(*true_p[k]), rng)
        pose = Pose2(*src)
        fused.update(registered_cloud(scan, pose), pose)  # as the Navigator's MapBuilder
        n += 1
    mm = fused.to_multimap(tuple(goal))
    free, solid = trav_truth_masks(world, mm.grid, config)
    tr, cv = mm["traversable"], mm["cover"]
    known = np.isfinite(tr)
    fp = world.footprint_mask(mm.grid)
    seen = np.isfinite(cv)
    lab = np.nan_to_num(cv, nan=0.0) >= config.shelter_cover_min
    bf = int(np.count_nonzero(known & free & (tr == 0)))
    return {"t_s": t_end, "n_scans": n, "blocked_free": bf,
            "blocked_free_rate": bf / max(int(np.count_nonzero(known & free)), 1),
            "free_in_solid": int(np.count_nonzero(known & solid & (tr == 1))),
            "cover_iou": np.count_nonzero(lab & fp & seen) / max(np.count_nonzero((lab | fp) & seen), 1),
            "false_cover_cells": int(np.count_nonzero(lab & ~fp & seen))}
