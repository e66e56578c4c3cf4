"""Small validation functions shared by the config dataclasses and the public entry
points (core layer)."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from encomp.errors import ConfigError, InputError


def finite(owner: str, name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{owner}.{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ConfigError(f"{owner}.{name} must be finite, got {value!r}")
    return v


def positive(owner: str, name: str, value: Any) -> float:
    v = finite(owner, name, value)
    if v <= 0:
        raise ConfigError(f"{owner}.{name} must be > 0, got {value!r}")
    return v


def non_negative(owner: str, name: str, value: Any) -> float:
    v = finite(owner, name, value)
    if v < 0:
        raise ConfigError(f"{owner}.{name} must be >= 0, got {value!r}")
    return v


def in_range(owner: str, name: str, value: Any, lo: float, hi: float) -> float:
    v = finite(owner, name, value)
    if not (lo <= v <= hi):
        raise ConfigError(f"{owner}.{name} must be in [{lo}, {hi}], got {value!r}")
    return v


def positive_int(owner: str, name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int,)) or value <= 0:
        raise ConfigError(f"{owner}.{name} must be a positive int, got {value!r}")
    return int(value)


def check_fields(obj: Any, **rules: Any) -> None:
    """Validate dataclass fields: ``rules`` maps field name to a checker above.

    Checkers taking bounds are passed as ``(checker, lo, hi)`` tuples.
    """
    owner = type(obj).__name__
    for name, rule in rules.items():
        value = getattr(obj, name)
        if isinstance(rule, tuple):
            fn, *args = rule
            fn(owner, name, value, *args)
        else:
            rule(owner, name, value)


def check_names(arg: str, values: Any, known: Any, what: str = "name") -> list[str]:
    """``values`` (a non-empty sequence of names) as a list, each one of ``known``.

    Raises:
        InputError: naming ``arg`` (the argument, e.g. ``--planners``), the first unknown
            value and the known names; or that ``values`` is empty.
    """
    known = list(known)
    values = [values] if isinstance(values, str) else list(values)
    if not values:
        raise InputError(f"{arg}: give at least one {what} (known: {', '.join(known)})")
    for v in values:
        if v not in known:
            raise InputError(f"{arg}: unknown {what} {v!r} (known: {', '.join(known)})")
    return values


def describe(value: Any, limit: int = 80) -> str:
    """A short ``repr`` of ``value`` for an error message (arrays by shape and dtype)."""
    if isinstance(value, np.ndarray) and value.size > 8:
        return f"array of shape {value.shape} and dtype {value.dtype}"
    r = repr(value)
    return r if len(r) <= limit else r[:limit - 3] + "..."


def as_float_array(name: str, value: Any) -> np.ndarray:
    """``np.asarray(value, dtype=float64)``; a value numpy cannot read as numbers (a string,
    a ragged list, an object) is an :class:`~encomp.errors.InputError` naming ``name``."""
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be numeric, got {describe(value)}") from None


def finite_scalar(name: str, value: Any, *, lo: float = -math.inf, hi: float = math.inf) -> float:
    """``value`` as a finite float in ``[lo, hi]``, else an :class:`~encomp.errors.InputError`
    naming ``name`` and the value (a bool, an array or a string is not a number)."""
    try:
        if isinstance(value, (bool, np.bool_, str, bytes)) or np.ndim(value) != 0:
            raise TypeError
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {describe(value)}") from None
    if not (math.isfinite(v) and lo <= v <= hi):
        rng = ("" if (lo, hi) == (-math.inf, math.inf) else f" >= {lo:g}" if hi == math.inf
               else f" <= {hi:g}" if lo == -math.inf else f" in [{lo:g}, {hi:g}]")
        raise InputError(f"{name} must be a finite number{rng}, got {describe(value)}")
    return v
