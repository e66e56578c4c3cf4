"""Reuse of vantage-point sweeps between ATAVE calls (stage layer; exact).

The closed loop runs ATAVE every replan from (nearly) the same vantage points,
and on every other replan on the same map (perception fuses every other scan;
only the belief moved). A sweep reads the height / ground / underside cells of
its range box (one cell beyond it with linear sampling) and its scalars
(observer cell, eye and ground height, target height, range, sampling, lines per
cell), so when none of those changed since the previous call its verdicts are
reused as they are: the result is bitwise the sweep's.

Why not re-walk only the lines through changed cells: a cell's verdict comes from
the line passing closest to its centre, but ``off`` keeps that offset as float32
with the verdict added (+4), so near-ties are broken differently for hidden and
seen lines and the deciding line is not a function of the geometry alone.

Entries are valid against the map of the previous call only: each call compares
its layers with the stored copies and keeps the entries it used.
"""
from __future__ import annotations

import math
import threading

import numba as nb
import numpy as np

from encomp.atave.viewshed import _sweep_one

__all__ = ["SweepCache", "sweep_cache"]


@nb.njit(cache=True)
def _diff_into(new, stored, changed):
    """``changed |= bits(new) != bits(stored)``, then ``stored = new`` (flat uint64 views, one pass)."""
    for k in range(new.shape[0]):
        a = new[k]
        if a != stored[k]:
            changed[k] = True
            stored[k] = a


class SweepCache:
    """Per-thread store of the last call's sweeps (see the module doc).

    Per ATAVE call: :meth:`begin` with the call's layers (float64, C order), then
    :meth:`sweep` per vantage point (the arguments of ``_sweep_one``), then :meth:`end`.
    """

    max_entries = 32

    def __init__(self):
        self._h = self._g = self._u = None
        self._entries: dict[tuple, tuple[np.ndarray, int]] = {}
        self._epoch = 0
        self._changed: np.ndarray | None = None
        self.stats = {"hit": 0, "full": 0}

    def clear(self) -> None:
        self._h = self._g = self._u = None
        self._entries.clear()
        self._changed = None

    @staticmethod
    def _key(i, j, z_eye, ground_o, tgt_h, range_c, interp, rays, has_under, under_is_h, shape) -> tuple:
        return (int(i), int(j), float(z_eye), float(ground_o), float(tgt_h), float(range_c), bool(interp), int(rays),
                bool(has_under), bool(under_is_h), tuple(shape))

    def begin(self, h: np.ndarray, gnd: np.ndarray, under: np.ndarray | None) -> None:
        """Compare the call's layers with the previous call's and keep copies of them."""
        self._epoch += 1
        same_kind = (self._h is not None and self._h.shape == h.shape and (under is None) == (self._u is None))
        if same_kind:
            ch = np.zeros(h.shape, dtype=np.bool_)
            flat = ch.reshape(-1)
            pairs = [(h, self._h), (gnd, self._g)] + ([] if under is None else [(under, self._u)])
            for a, b in pairs:
                _diff_into(np.ascontiguousarray(a).reshape(-1).view(np.uint64), b.reshape(-1).view(np.uint64), flat)
            self._changed = ch
        else:
            self._entries.clear()
            self._changed = None
            self._h, self._g = h.copy(), gnd.copy()
            self._u = None if under is None else under.copy()

    def end(self) -> None:
        """Drop the entries this call did not bring up to date (their base map is gone)."""
        for k in [k for k, (_, ep) in self._entries.items() if ep != self._epoch]:
            del self._entries[k]
        while len(self._entries) > self.max_entries:
            del self._entries[next(iter(self._entries))]

    def sweep(self, h, gnd, under, has_under, i, j, z_eye, ground_o, tgt_h, range_c, vis, off, interp, rays) -> None:
        """``_sweep_one(...)`` into ``vis``'s range box, or the previous call's verdicts when
        nothing it reads changed."""
        nx, ny = h.shape
        rc = int(math.floor(range_c))
        i0, i1, j0, j1 = max(0, i - rc), min(nx - 1, i + rc), max(0, j - rc), min(ny - 1, j + rc)
        box = (slice(i0, i1 + 1), slice(j0, j1 + 1))
        key = self._key(i, j, z_eye, ground_o, tgt_h, range_c, interp, rays, has_under, under is h, (nx, ny))
        e = self._entries.get(key)
        if e is not None and e[1] == self._epoch - 1 and self._changed is not None:
            # linear sampling reads one cell beyond the box: look one cell wider
            if not self._changed[max(0, i0 - 1): i1 + 2, max(0, j0 - 1): j1 + 2].any():
                vis[box] = e[0]
                self._entries[key] = (e[0], self._epoch)
                self.stats["hit"] += 1
                return
        _sweep_one(h, gnd, under, has_under, int(i), int(j), z_eye, ground_o, tgt_h, range_c, vis, off, interp, rays)
        self._entries.pop(key, None)
        self._entries[key] = (vis[box].copy(), self._epoch)
        self.stats["full"] += 1


_LOCAL = threading.local()


def sweep_cache() -> SweepCache:
    """This thread's cache."""
    c = getattr(_LOCAL, "cache", None)
    if c is None:
        c = _LOCAL.cache = SweepCache()
    return c
