"""``encomp/CovertNav-v0`` figures: one environment step (1 s of simulation at 10 Hz, one
LiDAR scan, maps, crop, reward) and one reset, on ``urban``. Empty without gymnasium."""
from __future__ import annotations

import numpy as np

from encomp.bench import median_ms


def run(reps: int, rng: np.random.Generator) -> dict[str, float]:
    try:
        from encomp.envs.covert_nav import CovertNavEnv
    except ImportError:  # the optional 'gym' extra is not installed
        return {}
    env = CovertNavEnv(scenario="urban")
    env.reset(seed=0)

    def step():
        _, _, term, trunc, _ = env.step(np.array([rng.uniform(0.3, 1.0), rng.uniform(-0.5, 0.5)]))
        if term or trunc:
            env.reset()

    step_ms = median_ms(step, reps)
    reset_ms = median_ms(lambda: env.reset(seed=int(rng.integers(1000))), max(3, reps // 4), warmup=1)
    return {"env_step_ms": step_ms, "env_reset_ms": reset_ms}
