"""Bounded exact Euclidean distance transform (core layer; numpy + numba).

``scipy.ndimage.distance_transform_edt`` on a 256² map costs ~3 ms; the closed loop
only needs distances up to a few metres (cover attraction), which a separable
pass bounded to ``R`` cells gives exactly in a fraction of that.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["bounded_sq_edt", "clipped_ramp"]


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
    # gt[j, i]: distance along row i to its nearest True cell (capped), stored column-major so
    # that the column pass below reads it contiguously
    gt = np.empty((ny, nx), dtype=np.int64)
    row = np.empty(ny, dtype=np.int64)
    for i in range(nx):
        last = -1
        for j in range(ny):
            if mask[i, j]:
                last = j
            row[j] = min(j - last, cap) if last >= 0 else cap
        last = -1
        for j in range(ny - 1, -1, -1):
            if mask[i, j]:
                last = j
            if last >= 0 and last - j < row[j]:
                row[j] = last - j
        for j in range(ny):
            gt[j, i] = row[j]
    big = (R + 1) * (R + 1) + 1
    R2 = R * R
    out = np.empty((nx, ny), dtype=np.int64)
    # per column: d²(i) = min over rows a with g(a) <= R of (i - a)² + g(a)², the lower envelope of
    # parabolas (Felzenszwalb & Huttenlocher). Intersections of integer parabolas are rationals
    # with denominators <= 2 nx, so their float values never straddle an integer wrongly, and
    # an intersection exactly on a row gives both parabolas the same value there: exact.
    v = np.empty(nx, dtype=np.int64)
    z = np.empty(nx + 1)
    col = np.empty(nx, dtype=np.int64)
    for j in range(ny):
        gc = gt[j]
        k = -1
        for a in range(nx):
            gg = gc[a]
            if gg >= cap:
                continue
            fa = gg * gg
            if k < 0:
                k = 0
                v[0] = a
                z[0] = -np.inf
                z[1] = np.inf
                continue
            s = 0.0
            while k >= 0:
                b = v[k]
                fb = gc[b] * gc[b]
                s = ((fa + a * a) - (fb + b * b)) / (2.0 * (a - b))
                if s <= z[k]:
                    k -= 1
                else:
                    break
            k += 1
            v[k] = a
            z[k] = -np.inf if k == 0 else s
            z[k + 1] = np.inf
        if k < 0:
            for i in range(nx):
                out[i, j] = big
            continue
        q = 0
        for i in range(nx):
            while z[q + 1] < i:
                q += 1
            b = v[q]
            d = (i - b) * (i - b) + gc[b] * gc[b]
            col[i] = d if d <= R2 else big
        for i in range(nx):
            out[i, j] = col[i]
    return out


@nb.njit(cache=True)
def clipped_ramp(d2, R, resolution_m, near_m, far_m):
    """``clip((√d2·res − near) / (far − near), 0, 1)`` with ``+inf`` distance where
    ``d2 > R²`` (:func:`bounded_sq_edt`'s "farther" cells), ``(nx, ny)`` float64 in one pass:
    bit for bit the numpy expression (IEEE square root; the clip sees no NaN or −0 here)."""
    nx, ny = d2.shape
    out = np.empty((nx, ny))
    R2 = R * R
    span = far_m - near_m
    for i in range(nx):
        for j in range(ny):
            q = d2[i, j]
            d = math.inf if q > R2 else math.sqrt(float(q)) * resolution_m
            x = (d - near_m) / span
            if x < 0.0:
                x = 0.0
            elif x > 1.0:
                x = 1.0
            out[i, j] = x
    return out
