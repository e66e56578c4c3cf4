"""Reference paths for tracking: validated waypoint polylines with arc-length queries."""
from __future__ import annotations

import math

import numpy as np

from encomp._validate import as_float_array
from encomp.errors import InputError
from encomp.geometry import wrap_angle

__all__ = ["ReferencePath", "pure_pursuit", "unicycle_step", "unicycle_rollout"]


class ReferencePath:
    """A waypoint polyline in the world frame, parameterised by arc length ``s`` (m).

    Consecutive duplicate waypoints (closer than ``dedupe_tol_m``) are dropped,
    as documented: they carry no direction. A path with fewer than two distinct
    waypoints, or with NaN/inf, raises :class:`InputError` naming the value.

    Args:
        waypoints_xy_m: ``(N, 2)`` waypoints, m.
    """

    def __init__(self, waypoints_xy_m, dedupe_tol_m: float = 1e-6):
        p = as_float_array("waypoints_xy_m", waypoints_xy_m)
        if p.ndim != 2 or p.shape[1] != 2:
            raise InputError(f"waypoints_xy_m must have shape (N, 2), got {p.shape}")
        if not np.all(np.isfinite(p)):
            bad = p[~np.all(np.isfinite(p), axis=1)][0]
            raise InputError(f"waypoints_xy_m contains a non-finite waypoint {bad.tolist()}")
        if len(p) < 2:
            raise InputError(f"waypoints_xy_m needs at least 2 waypoints, got {len(p)}: {p.tolist()}")
        keep = np.concatenate([[True], np.hypot(*np.diff(p, axis=0).T) > dedupe_tol_m])
        q = p[keep]
        if len(q) < 2:
            raise InputError(f"waypoints_xy_m has fewer than 2 distinct waypoints: {p.tolist()}")
        self.xy = q
        seg = np.diff(q, axis=0)
        self.seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self.seg_yaw = np.arctan2(seg[:, 1], seg[:, 0])
        self.s = np.concatenate([[0.0], np.cumsum(self.seg_len)])

    @property
    def length_m(self) -> float:
        return float(self.s[-1])

    def project(self, xy_m, s_min: float = 0.0, s_max: float | None = None) -> float:
        """Arc length of the point of the path nearest ``xy_m`` with ``s`` in ``[s_min, s_max]``
        (the smallest such ``s`` when several are equally near)."""
        x = np.asarray(xy_m, dtype=np.float64)[:2]
        a, d = self.xy[:-1], np.diff(self.xy, axis=0)
        t = np.clip(np.einsum("ij,ij->i", x - a, d) / np.maximum(self.seg_len ** 2, 1e-12), 0.0, 1.0)
        s_cand = self.s[:-1] + t * self.seg_len
        lo, hi = s_min, self.length_m if s_max is None else s_max
        s_cand = np.clip(s_cand, lo, hi)
        pts = self.point(s_cand)
        dist = np.hypot(pts[:, 0] - x[0], pts[:, 1] - x[1])
        # the first of the nearest (within 1 nm): on a path that retraces itself the two legs are
        # equally near up to rounding, and the earlier one keeps progress monotone
        return float(s_cand[int(np.flatnonzero(dist <= dist.min() + 1e-9)[0])])

    def point(self, s) -> np.ndarray:
        """``(..., 2)`` positions at arc lengths ``s`` (clamped to the path)."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length_m)
        return np.stack([np.interp(s, self.s, self.xy[:, 0]), np.interp(s, self.s, self.xy[:, 1])], axis=-1)

    def heading(self, s) -> np.ndarray:
        """Tangent heading, rad, at arc lengths ``s`` (the segment's direction)."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length_m)
        k = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.seg_yaw) - 1)
        return self.seg_yaw[k]

    def distance(self, xy_m) -> np.ndarray:
        """Distance, m, from points ``(..., 2)`` to the polyline (cross-track error)."""
        x = np.asarray(xy_m, dtype=np.float64)
        flat = x.reshape(-1, 2)
        a, d = self.xy[:-1], np.diff(self.xy, axis=0)
        t = np.clip(np.einsum("nij,ij->ni", flat[:, None, :] - a[None], d) / np.maximum(self.seg_len ** 2, 1e-12),
                    0.0, 1.0)
        proj = a[None] + t[..., None] * d[None]
        dist = np.hypot(proj[..., 0] - flat[:, None, 0], proj[..., 1] - flat[:, None, 1]).min(axis=1)
        return dist.reshape(x.shape[:-1])


#: a vertex where the path turns by more than this is a cusp (the path doubles back)
_CUSP_RAD = math.radians(120.0)


def pure_pursuit(path: ReferencePath, pose, speed_mps: float, lookahead_m: float = 1.5, s_min_m: float = 0.0,
                 window_m: float | None = None, omega_max_radps: float = 1.5,
                 turn_in_place_rad: float = math.radians(60.0)) -> tuple[float, float, float]:
    """Pure pursuit: ``(v m/s, ω rad/s, s m)`` steering ``pose`` (``Pose2``, world frame) at the
    first point of ``path`` beyond the robot's projection ``s`` that is ``lookahead_m`` away.

    The projection is searched in ``[s_min_m, s_min_m + window_m]`` (the whole path from
    ``s_min_m`` when ``window_m`` is None): passing back the returned ``s`` as ``s_min_m`` keeps
    progress monotone on a path that doubles back on itself. ``ω = 2 v sin(α) / d`` (α the
    bearing of the target, d its distance), clipped to ``omega_max_radps``; the goal point never
    lies beyond a cusp (a vertex turning by more than 120°) ahead of the robot, so it drives into a
    U-turn's apex before turning back; with the target more
    than ``turn_in_place_rad`` off the heading the robot turns in place. Reference drives and
    baselines use it; the Navigator tracks with the MPC.
    """
    xy = np.array([pose.x_m, pose.y_m])
    s = path.project(xy, s_min_m, None if window_m is None else min(s_min_m + window_m, path.length_m))
    # the goal point: the first point past s at least lookahead_m from the robot (searched every
    # 5 cm over 3 lookaheads of path), else the farthest one searched; by distance, not arc length,
    # so at a U-turn the robot reaches the apex before the target swings back along the return
    end = s + 3.0 * lookahead_m
    turn = np.abs(wrap_angle(np.diff(path.seg_yaw)))
    cusps = path.s[1:-1][turn > _CUSP_RAD]
    cusps = cusps[cusps > s + 1e-6]
    if len(cusps):  # never past a cusp (a U-turn) the robot has not reached
        end = min(end, float(cusps[0]))
    ahead = path.point(np.append(np.arange(s, end, 0.05), end))
    far = np.hypot(ahead[:, 0] - xy[0], ahead[:, 1] - xy[1]) >= lookahead_m
    tgt = ahead[int(np.argmax(far))] if far.any() else ahead[-1]
    alpha = float(wrap_angle(math.atan2(tgt[1] - xy[1], tgt[0] - xy[0]) - pose.yaw_rad))
    if abs(alpha) > turn_in_place_rad:
        return 0.0, math.copysign(omega_max_radps, alpha), s
    d = max(float(np.hypot(*(tgt - xy))), 1e-3)
    return float(speed_mps), float(np.clip(2.0 * speed_mps * math.sin(alpha) / d, -omega_max_radps, omega_max_radps)), s


def unicycle_step(state, v_mps: float, omega_radps: float, dt_s: float) -> np.ndarray:
    """Exact unicycle integration over ``dt_s`` with constant (v, ω): ``(x, y, yaw) -> (x, y, yaw)``."""
    x, y, th = (float(c) for c in np.asarray(state, dtype=np.float64)[:3])
    if abs(omega_radps) < 1e-9:
        return np.array([x + v_mps * dt_s * np.cos(th), y + v_mps * dt_s * np.sin(th), th])
    th1 = th + omega_radps * dt_s
    r = v_mps / omega_radps
    return np.array([x + r * (np.sin(th1) - np.sin(th)), y - r * (np.cos(th1) - np.cos(th)), wrap_angle(th1)])


def unicycle_rollout(state, v_mps: np.ndarray, omega_radps: np.ndarray, dt_s: float, n_steps: int) -> np.ndarray:
    """Constant-(v, ω) arcs for many candidates at once.

    Args:
        state: ``(3,)`` start pose.
        v_mps, omega_radps: ``(K,)`` candidate commands.
    Returns:
        ``(K, n_steps, 3)`` poses after steps ``1..n_steps`` of ``dt_s``.
    """
    x, y, th = (float(c) for c in np.asarray(state, dtype=np.float64)[:3])
    v = np.asarray(v_mps, dtype=np.float64)[:, None]
    w = np.asarray(omega_radps, dtype=np.float64)[:, None]
    t = dt_s * np.arange(1, n_steps + 1)[None, :]
    th1 = th + w * t
    small = np.abs(w) < 1e-9
    w_safe = np.where(small, 1.0, w)
    xs = np.where(small, x + v * t * np.cos(th), x + v / w_safe * (np.sin(th1) - np.sin(th)))
    ys = np.where(small, y + v * t * np.sin(th), y - v / w_safe * (np.cos(th1) - np.cos(th)))
    return np.stack([xs, ys, np.broadcast_to(th1, xs.shape)], axis=-1)
