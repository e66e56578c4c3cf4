"""Reference paths for tracking: validated waypoint polylines with arc-length queries."""
from __future__ import annotations

import numpy as np

from encomp._validate import as_float_array
from encomp.errors import InputError
from encomp.geometry import wrap_angle

__all__ = ["ReferencePath", "unicycle_step", "unicycle_rollout"]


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
        """Arc length of the point of the path nearest ``xy_m`` with ``s`` in ``[s_min, s_max]``."""
        x = np.asarray(xy_m, dtype=np.float64)[:2]
        a, d = self.xy[:-1], np.diff(self.xy, axis=0)
        t = np.clip(np.einsum("ij,ij->i", x - a, d) / np.maximum(self.seg_len ** 2, 1e-12), 0.0, 1.0)
        s_cand = self.s[:-1] + t * self.seg_len
        lo, hi = s_min, self.length_m if s_max is None else s_max
        s_cand = np.clip(s_cand, lo, hi)
        pts = self.point(s_cand)
        return float(s_cand[int(np.argmin(np.hypot(pts[:, 0] - x[0], pts[:, 1] - x[1])))])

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
