"""TUM trajectory files and absolute trajectory error (ATE).

TUM format (read by evo and most SLAM tools): one pose per line,
``timestamp tx ty tz qx qy qz qw``, space separated, ``#`` comments. Planar
poses are written with ``tz = 0`` and the yaw as a rotation about z.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from encomp._io import atomic_path
from encomp.errors import InputError

__all__ = ["write_tum", "read_tum", "AteResult", "ate_rmse", "associate"]


def _check_traj(t_s, poses) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t_s, dtype=np.float64).ravel()
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape != (len(t), 3):
        raise InputError(f"poses must have shape ({len(t)}, 3) (x, y, yaw), got {p.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
        raise InputError("t_s and poses must be finite")
    if len(t) > 1 and np.any(np.diff(t) <= 0):
        k = int(np.argmin(np.diff(t)))
        raise InputError(f"t_s must be strictly increasing; t_s[{k}]={t[k]} >= t_s[{k+1}]={t[k+1]}")
    return t, p


def write_tum(path: str | os.PathLike, t_s, poses) -> None:
    """Write planar poses ``(N, 3)`` (x, y, yaw) at times ``(N,)`` as a TUM file (atomically)."""
    t, p = _check_traj(t_s, poses)
    half = 0.5 * p[:, 2]
    rows = np.column_stack([t, p[:, 0], p[:, 1], np.zeros(len(t)), np.zeros(len(t)), np.zeros(len(t)),
                            np.sin(half), np.cos(half)])
    with atomic_path(path) as tmp, open(tmp, "w") as f:
        f.write("# timestamp tx ty tz qx qy qz qw\n")
        np.savetxt(f, rows, fmt="%.9f")


def read_tum(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM file: ``(t_s (N,), poses (N, 3))`` with yaw from the quaternion (rotation about z)."""
    rows = []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            parts = line.replace(",", " ").split()
            if len(parts) != 8:
                raise InputError(f"{path}: line {n}: TUM needs 8 numbers, got {len(parts)}")
            try:
                rows.append([float(v) for v in parts])
            except ValueError:
                raise InputError(f"{path}: line {n}: not a number in {line!r}") from None
    a = np.array(rows, dtype=np.float64).reshape(-1, 8)
    qx, qy, qz, qw = a[:, 4], a[:, 5], a[:, 6], a[:, 7]
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return a[:, 0], np.column_stack([a[:, 1], a[:, 2], yaw])


def associate(t_a, t_b, max_dt_s: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``(ia, ib)`` matching each time in ``t_a`` to the nearest in ``t_b`` within ``max_dt_s``."""
    ta, tb = np.asarray(t_a, dtype=float), np.asarray(t_b, dtype=float)
    j = np.clip(np.searchsorted(tb, ta), 1, len(tb) - 1) if len(tb) > 1 else np.zeros(len(ta), int)
    if len(tb) > 1:
        j = np.where(np.abs(tb[j - 1] - ta) <= np.abs(tb[j] - ta), j - 1, j)
    ok = np.abs(tb[j] - ta) <= max_dt_s
    return np.nonzero(ok)[0], j[ok]


@dataclass(frozen=True)
class AteResult:
    """Absolute trajectory error of the positions, m (``errors_m`` per matched pose)."""

    rmse_m: float
    mean_m: float
    max_m: float
    errors_m: np.ndarray
    aligned: bool


def ate_rmse(est_xy, ref_xy, align: bool = False) -> AteResult:
    """ATE between matched positions ``(N, 2)`` (rows already associated).

    ``align=False`` compares in the common world frame (what evo's ``evo_ape``
    reports without ``-a``); ``align=True`` first applies the least-squares
    rigid 2-D transform (Umeyama, no scale) taking ``est`` onto ``ref``.
    """
    e = np.asarray(est_xy, dtype=np.float64)[:, :2]
    r = np.asarray(ref_xy, dtype=np.float64)[:, :2]
    if e.shape != r.shape or len(e) == 0:
        raise InputError(f"est_xy and ref_xy must be matching non-empty (N, 2) arrays, got {e.shape} and {r.shape}")
    if align:
        me, mr = e.mean(axis=0), r.mean(axis=0)
        H = (e - me).T @ (r - mr)
        U, _, Vt = np.linalg.svd(H)
        D = np.diag([1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
        R = Vt.T @ D @ U.T
        e = (R @ (e - me).T).T + mr
    err = np.hypot(e[:, 0] - r[:, 0], e[:, 1] - r[:, 1])
    return AteResult(float(math.sqrt(np.mean(err ** 2))), float(err.mean()), float(err.max()), err, align)
