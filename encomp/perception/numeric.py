"""numba functions several perception steps share: exact division by a power-of-two cell size, a
polynomial atan2, and the records the kernels take (a grid's geometry, a processed scan's points).

The records are ``typing.NamedTuple``\\ s; a kernel takes one as a single argument, in its field
order. The package passes them as plain tuples (``tuple(record)``): numba's dispatcher types a
plain tuple in C but a named one through Python, about 1.5 µs more per call.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from encomp.grid import SNAP_CELLS, GridSpec

__all__ = ["CellGrid", "ScanPoints", "cell_grid", "divide", "exact_recip", "fast_atan2"]


class CellGrid(NamedTuple):
    """A :class:`~encomp.grid.GridSpec` as the kernels take it: a point ``(x, y)`` (world, m)
    falls in cell ``(floor((x − x0)/d + snap), floor((y − y0)/d + snap))`` of ``nx × ny``."""

    x0: float
    y0: float
    d: float
    nx: int
    ny: int
    snap: float


def cell_grid(grid: GridSpec) -> CellGrid:
    """The kernel record of ``grid`` (its snap is :data:`encomp.grid.SNAP_CELLS`)."""
    return CellGrid(grid.x_min_m, grid.y_min_m, grid.resolution_m, grid.nx, grid.ny, SNAP_CELLS)


class ScanPoints(NamedTuple):
    """The per-point arrays of a processed scan (all of length ``N``).

    Attributes:
        points: ``(N, 3)`` float64 world x, y, z, m.
        hag: height above the scan's ground surface, m.
        band_h: height tested against the cover band (``ScanResult.band_height_m``), m.
        is_ground: bool, ground point.
        is_cover: bool, the point counts as cover.
    """

    points: np.ndarray
    hag: np.ndarray
    band_h: np.ndarray
    is_ground: np.ndarray
    is_cover: np.ndarray


@nb.njit(cache=True)
def exact_recip(c):
    """``1/c`` when ``c`` is a power of two (then ``v * (1/c)`` equals ``v / c`` bit for bit: both
    are the correctly rounded ``v·2⁻ᵏ``), else 0 (divide)."""
    m, e = math.frexp(c)
    return 1.0 / c if m == 0.5 and e > -500 and e < 500 else 0.0


@nb.njit(cache=True, inline="always")
def divide(v, c, ic):
    """``v / c``, by the exact reciprocal ``ic = exact_recip(c)`` when there is one (a
    multiplication is several times cheaper than a division)."""
    return v * ic if ic != 0.0 else v / c


@nb.njit(cache=True, inline="always")
def fast_atan2(y, x):
    """atan2 to ~1e-5 rad (minimax polynomial on one octant; ~5x faster than libm's here)."""
    ax = abs(x)
    ay = abs(y)
    if ax == 0.0 and ay == 0.0:
        return 0.0
    swap = ay > ax
    # selects, not branches (the octant is random to the branch predictor): the same values
    t = (ax if swap else ay) / (ay if swap else ax)
    t2 = t * t
    a = t * (0.99997726 + t2 * (-0.33262347 + t2 * (0.19354346 + t2 * (-0.11643287 + t2 * (0.05265332
                                                                                        - 0.01172120 * t2)))))
    a = 0.5 * np.pi - a if swap else a
    a = np.pi - a if x < 0.0 else a
    return -a if y < 0.0 else a
