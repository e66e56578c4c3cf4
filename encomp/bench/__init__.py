"""``encomp bench``: speed figures of every stage (top layer).

Each stage has a module here with ``run(reps: int, rng) -> dict[str, float]``
returning medians in ms (keys end in ``_ms``). Add its name to ``STAGES``.
Medians over repeated runs, never single timings: the machines are noisy.
"""
from __future__ import annotations

import importlib
import time
from typing import Callable

import numpy as np

STAGES = ["sim", "learned"]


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
