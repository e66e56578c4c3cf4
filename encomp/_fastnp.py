"""Exact one-pass replacements of numpy calls on the closed loop's hot path (core layer;
numpy + numba).

``np.nan_to_num`` makes a copy and then three masked passes (NaN, +inf, -inf); on a 256²
map that is 0.2–0.8 ms, five times per replan. :func:`nan_to_num` does the same in one
pass and returns the same bits (same layout as numpy's copy: C or Fortran order kept).
"""
from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["nan_to_num", "nanmedian"]

_F64_MAX = float(np.finfo(np.float64).max)


@nb.njit(cache=True)
def _n2n(src, dst, nan, posinf, neginf):
    for k in range(src.shape[0]):
        v = src[k]
        if v != v:
            v = nan
        elif v == np.inf:
            v = posinf
        elif v == -np.inf:
            v = neginf
        dst[k] = v


def nan_to_num(a, nan: float = 0.0, posinf: float | None = None, neginf: float | None = None) -> np.ndarray:
    """``np.nan_to_num(a, nan=nan, posinf=posinf, neginf=neginf)`` (a new array, bit for bit
    numpy's) for float64 arrays; other inputs go to numpy."""
    if not (isinstance(a, np.ndarray) and type(a) is np.ndarray and a.dtype == np.float64 and a.ndim >= 1):
        return np.nan_to_num(a, nan=nan, posinf=posinf, neginf=neginf)
    pos = _F64_MAX if posinf is None else float(posinf)
    neg = -_F64_MAX if neginf is None else float(neginf)
    if a.flags.c_contiguous:
        out = np.empty(a.shape, dtype=np.float64)
        _n2n(a.reshape(-1), out.reshape(-1), float(nan), pos, neg)
        return out
    if a.flags.f_contiguous:
        out = np.empty(a.shape, dtype=np.float64, order="F")
        _n2n(a.T.reshape(-1), out.T.reshape(-1), float(nan), pos, neg)
        return out
    return np.nan_to_num(a, nan=nan, posinf=posinf, neginf=neginf)


@nb.njit(cache=True)
def _finite_median(a):
    """(median of the non-NaN values of flat ``a``, their count): numba's median takes the
    same order statistics as numpy's and averages the two middle ones the same way (numpy's
    mean adds them to 0.0 first, which only changes the sign of a zero)."""
    buf = np.empty(a.shape[0])
    n = 0
    for k in range(a.shape[0]):
        v = a[k]
        if v == v:
            buf[n] = v
            n += 1
    if n == 0:
        return np.nan, 0
    return np.median(buf[:n]), n


def nanmedian(a) -> float:
    """``float(np.nanmedian(a))`` over all elements of a float64 array (one pass to drop the
    NaN, a selection for the middle); other inputs, all-NaN ones and a zero median (whose
    sign numpy's averaging decides) go to numpy."""
    if not (isinstance(a, np.ndarray) and type(a) is np.ndarray and a.dtype == np.float64 and a.size):
        return float(np.nanmedian(a))
    m, n = _finite_median(np.ascontiguousarray(a).reshape(-1))
    if n == 0 or m == 0.0:
        return float(np.nanmedian(a))
    return float(m)
