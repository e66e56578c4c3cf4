"""The paper's evaluation metrics, measured on ground truth the robot never sees.

* success — the goal reached within tolerance before the time limit, no collision,
  not detected;
* navigation time and trajectory length — over successful runs (aggregated later);
* threat exposure % — share of time some threat has true 3-D line of sight to the
  robot's body within its range and field of view (ray cast on the true geometry);
* cover utilization % — share of time the robot is next to a true cover object:
  within ``cover_radius_m`` of the solid footprint of a building, box, wall, tree
  trunk or bush (the paper's "time spent in high cover density areas", read on the
  true geometry rather than on the robot's own cover map);
* pose RMSE / max — position error of the pose the robot navigated by (its own
  estimate, as the policy reported it each step) against the true pose: the closed
  loop's localization figure (NaN when the policy reports no estimate).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from encomp import _validate as V

__all__ = ["EvalConfig", "RunMetrics", "compute_metrics"]


@dataclass(frozen=True)
class EvalConfig:
    """Metric settings. ``cover_radius_m``: how close to a cover object counts as using it."""

    cover_radius_m: float = 3.0

    def __post_init__(self) -> None:
        V.check_fields(self, cover_radius_m=V.positive)


@dataclass(frozen=True)
class RunMetrics:
    success: bool
    reached_goal: bool
    collided: bool
    detected: bool
    timed_out: bool
    time_s: float
    length_m: float
    exposure_pct: float
    cover_pct: float
    steps: int
    pose_rmse_m: float = float("nan")
    pose_max_err_m: float = float("nan")

    def as_dict(self) -> dict:
        return asdict(self)


def compute_metrics(t_s: np.ndarray, xy_m: np.ndarray, exposed: np.ndarray, cover_clearance_m: np.ndarray,
                    reached_goal: bool, collided: bool, detected: bool, timed_out: bool,
                    config: EvalConfig = EvalConfig(), est_xy_m: np.ndarray | None = None) -> RunMetrics:
    """Metrics of one run from its true per-step record.

    Args:
        t_s: ``(N,)`` step times; xy_m: ``(N, 2)`` true positions; exposed: ``(N,)`` bool
        ground-truth sight; cover_clearance_m: ``(N,)`` distance to the nearest true cover footprint;
        est_xy_m: ``(N, 2)`` the robot's own position estimate per step (NaN rows: none given).
    """
    xy = np.asarray(xy_m, dtype=float)
    n = len(xy)
    length = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if n > 1 else 0.0
    exp = np.asarray(exposed, dtype=bool)
    cov = np.asarray(cover_clearance_m, dtype=float) <= config.cover_radius_m
    # step k's state holds for the interval after it; the last sample closes the run
    w = np.ones(n) if n < 2 else np.append(np.diff(t_s), 0.0)
    tot = w.sum() if w.sum() > 0 else 1.0
    rmse = mx = float("nan")
    if est_xy_m is not None and len(est_xy_m) == n:
        err = np.hypot(*(np.asarray(est_xy_m, dtype=float) - xy).T)
        err = err[np.isfinite(err)]
        if len(err):
            rmse, mx = float(np.sqrt(np.mean(err ** 2))), float(err.max())
    return RunMetrics(
        success=bool(reached_goal and not collided and not detected),
        reached_goal=bool(reached_goal), collided=bool(collided), detected=bool(detected), timed_out=bool(timed_out),
        time_s=float(t_s[-1] - t_s[0]) if n else 0.0, length_m=length,
        exposure_pct=100.0 * float((w * exp).sum() / tot), cover_pct=100.0 * float((w * cov).sum() / tot), steps=n,
        pose_rmse_m=rmse, pose_max_err_m=mx,
    )
