"""``encomp bench``: speed figures of every stage (top layer).

Each stage has a module here with ``run(reps: int, rng) -> dict[str, float]``
returning medians in ms (keys end in ``_ms``). Modules are discovered: adding
``encomp/bench/<stage>.py`` adds the stage (``_ORDER`` only sets the order).
Medians over repeated runs, never single timings: the machines are noisy.
"""
from __future__ import annotations

import importlib
import pkgutil
import time
from typing import Callable

import numpy as np

_ORDER = ["sim", "perception", "atave", "planners", "control", "localization", "critic", "cycle"]


def _stages() -> list[str]:
    import encomp.bench as pkg

    found = [m.name for m in pkgutil.iter_modules(pkg.__path__) if not m.name.startswith("_")]
    return [n for n in _ORDER if n in found] + sorted(n for n in found if n not in _ORDER)


STAGES = _stages()


def median_ms(fn: Callable[[], object], reps: int, warmup: int = 2) -> float:
    """Median wall time of ``fn()`` over ``reps`` calls after ``warmup`` calls, ms."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times))


def run_all(reps: int = 20, seed: int = 0, stages: list[str] | None = None) -> dict[str, float]:
    out: dict[str, float] = {}
    for name in stages or STAGES:
        mod = importlib.import_module(f"encomp.bench.{name}")
        out.update(mod.run(reps, np.random.default_rng(seed)))
    return out
