"""Content-keyed memo of a pure function's last results (core layer; numpy only).

The closed loop replans every cycle on maps of which most layers did not change
since the previous cycle (perception fuses every other scan; the obstacle layer
changes far more slowly than φ). A :class:`LastResults` keeps the last few
``(inputs, output)`` pairs of one pure function and answers a call whose inputs
are **bitwise** equal to stored ones with a copy of the stored output, so a hit
returns exactly what the computation would (arrays are compared byte for byte:
same shape, dtype and bits; NaN payloads and signed zeros included, so a miss is
always the conservative answer). Inputs are stored as copies and outputs are
handed out as copies: callers may mutate either without corrupting the memo.
"""
from __future__ import annotations

import math
import threading
from typing import Any, Callable

import numpy as np

__all__ = ["same_bits", "LastResults"]


def same_bits(a, b) -> bool:
    """True when ``a`` and ``b`` are equal scalars/None or arrays with equal shape, dtype and bytes."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)):
            return False
        if a.shape != b.shape or a.dtype != b.dtype:
            return False
        if a.size == 0:
            return True
        a = np.ascontiguousarray(a)
        b = np.ascontiguousarray(b)
        isz = a.dtype.itemsize
        view = {8: np.uint64, 4: np.uint32, 2: np.uint16, 1: np.uint8}.get(isz)
        if view is None or a.dtype.kind not in "biufc" or (a.dtype.kind == "c"):
            return a.tobytes() == b.tobytes()
        return bool(np.array_equal(a.reshape(-1).view(view), b.reshape(-1).view(view)))
    if type(a) is not type(b):
        return False
    if isinstance(a, float):  # -0.0 and 0.0 may give different results; NaN never matches
        return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)
    return a == b


def _copy(x):
    if isinstance(x, np.ndarray):
        return x.copy()
    if isinstance(x, tuple):
        return tuple(_copy(v) for v in x)
    return x


class LastResults:
    """Memo of the last ``size`` calls of ``fn(*args)`` keyed on the arguments' contents.

    ``args`` are arrays or hashable scalars (compared with :func:`same_bits`); ``fn``
    must be pure (its output depends on the arguments' contents only). The output is
    an array, a tuple of arrays/scalars, or a scalar.
    """

    def __init__(self, fn: Callable[..., Any], size: int = 2):
        self.fn = fn
        self.size = int(size)
        self._entries: list[tuple[tuple, Any]] = []
        self._lock = threading.Lock()
        self.hits = self.misses = 0

    def __call__(self, *args):
        with self._lock:
            for k, (key, out) in enumerate(self._entries):
                if len(key) == len(args) and all(same_bits(x, y) for x, y in zip(key, args)):
                    self.hits += 1
                    if k:  # most recent first
                        self._entries.insert(0, self._entries.pop(k))
                    return _copy(out)
        out = self.fn(*args)
        with self._lock:
            self.misses += 1
            self._entries.insert(0, (tuple(_copy(a) for a in args), _copy(out)))
            del self._entries[self.size:]
        return out

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()
