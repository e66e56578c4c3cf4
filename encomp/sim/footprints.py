"""Object footprints in the plane: signed distance to the nearest solid footprint (simulator layer).

Pure numpy on :class:`~encomp.sim.ObjectSpec` tuples (boxes by their rotated
rectangles, round objects by their footprint radius); used by scenario validation,
world generation, the true world and the evaluation.
"""
from __future__ import annotations

import numpy as np

__all__ = ["footprint_arrays", "objects_clearance", "point_in_objects"]


def footprint_arrays(objects: tuple) -> tuple:
    """The footprints of ``objects`` (``ObjectSpec`` tuple) as arrays, for repeated
    :func:`objects_clearance` calls on the same objects."""
    boxes = [(k, o) for k, o in enumerate(objects) if o.is_box]
    rounds = [(k, o) for k, o in enumerate(objects) if not o.is_box]
    bidx = np.array([k for k, _ in boxes], dtype=np.int64)
    bc = np.array([o.center for _, o in boxes], dtype=np.float64).reshape(-1, 2)
    bh = np.array([(0.5 * o.size[0], 0.5 * o.size[1]) for _, o in boxes], dtype=np.float64).reshape(-1, 2)
    byaw = np.radians(np.array([o.yaw_deg for _, o in boxes], dtype=np.float64))
    ridx = np.array([k for k, _ in rounds], dtype=np.int64)
    rc = np.array([o.center for _, o in rounds], dtype=np.float64).reshape(-1, 2)
    rr = np.array([o.footprint_radius_m for _, o in rounds], dtype=np.float64)
    return bidx, bc, bh, byaw, ridx, rc, rr


def objects_clearance(objects: tuple, xy: np.ndarray, arrays=None) -> tuple[np.ndarray, np.ndarray]:
    """Distance (m) from points ``(N, 2)`` to the nearest solid footprint (negative
    inside), and the index of that object (-1 when there are no objects)."""
    xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
    bidx, bc, bh, byaw, ridx, rc, rr = arrays if arrays is not None else footprint_arrays(objects)
    best = np.full(len(xy), np.inf)
    arg = np.full(len(xy), -1, dtype=np.int64)
    if len(bidx):
        d = xy[:, None, :] - bc[None]
        c, s = np.cos(byaw)[None], np.sin(byaw)[None]
        lx = c * d[..., 0] + s * d[..., 1]
        ly = -s * d[..., 0] + c * d[..., 1]
        qx = np.abs(lx) - bh[None, :, 0]
        qy = np.abs(ly) - bh[None, :, 1]
        outside = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0))
        inside = np.minimum(np.maximum(qx, qy), 0)
        sd = outside + inside
        k = np.argmin(sd, axis=1)
        v = sd[np.arange(len(xy)), k]
        upd = v < best
        best[upd], arg[upd] = v[upd], bidx[k[upd]]
    if len(ridx):
        sd = np.hypot(xy[:, None, 0] - rc[None, :, 0], xy[:, None, 1] - rc[None, :, 1]) - rr[None]
        k = np.argmin(sd, axis=1)
        v = sd[np.arange(len(xy)), k]
        upd = v < best
        best[upd], arg[upd] = v[upd], ridx[k[upd]]
    return best, arg


def point_in_objects(objects: tuple, xy: np.ndarray, clearance_m: float = 0.0) -> int:
    """Index of the first object whose footprint is within ``clearance_m`` of point
    ``xy`` (2,), or -1."""
    if not objects:
        return -1
    d, k = objects_clearance(objects, np.asarray(xy, dtype=np.float64)[None])
    return int(k[0]) if d[0] <= clearance_m else -1
