"""Bounded exact Euclidean distance transform (core layer; numpy + numba).

``scipy.ndimage.distance_transform_edt`` on a 256² map costs ~3 ms; the closed loop
only needs distances up to a few metres (cover attraction), which a separable
pass bounded to ``R`` cells gives exactly in a fraction of that.
"""
from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["bounded_sq_edt"]


@nb.njit(cache=True)
def bounded_sq_edt(mask, R):
    """Squared centre distance (cells², int64) from each cell to the nearest True cell of
    ``mask`` ``(nx, ny)`` bool, exact where it is ``<= R²``; any value ``> R²`` only says
    "farther than R" (its exact value is not computed).

    Separable: per row the distance to the nearest True cell of that row (capped at R + 1),
    then ``d² = min over |di| <= R of di² + g(i + di, j)²``. A term with a capped ``g``
    exceeds R², so every result ``<= R²`` comes from exact terms and equals the true
    ``min (di² + dj²)`` (the squared distance ``scipy.ndimage.distance_transform_edt`` takes
    the root of)."""
    nx, ny = mask.shape
    cap = R + 1
    g = np.empty((nx, ny), dtype=np.int64)
    for i in range(nx):
        last = -1
        for j in range(ny):
            if mask[i, j]:
                last = j
            g[i, j] = min(j - last, cap) if last >= 0 else cap
        last = -1
        for j in range(ny - 1, -1, -1):
            if mask[i, j]:
                last = j
            if last >= 0:
                d = last - j
                if d < g[i, j]:
                    g[i, j] = d
    big = (R + 1) * (R + 1) + 1
    out = np.empty((nx, ny), dtype=np.int64)
    for i in range(nx):
        a0 = max(0, i - R)
        a1 = min(nx - 1, i + R)
        for j in range(ny):
            best = big
            for a in range(a0, a1 + 1):
                gg = g[a, j]
                if gg < cap:
                    di = a - i
                    v = di * di + gg * gg
                    if v < best:
                        best = v
            out[i, j] = best
    return out
