"""Critic figures: ranking 16 candidate paths with the shipped critic (CPU)."""
from __future__ import annotations

import numpy as np

from encomp.bench import median_ms


def run(reps: int, rng: np.random.Generator) -> dict[str, float]:
    from encomp.geometry import Pose2
    from learned.critic import load_default_critic
    from learned.synthetic import synthetic_world

    critic = load_default_critic()
    world = synthetic_world(rng)
    pose = Pose2(40.0, 40.0, 0.3)
    goal = (60.0, 55.0)
    th = np.linspace(-1.5, 1.5, 16)
    cands = [np.stack([40 + np.linspace(0, 15, 30) * np.cos(t), 40 + np.linspace(0, 15, 30) * np.sin(t)], 1)
             for t in th]
    state = critic.observe(world, pose, goal)
    rank_ms = median_ms(lambda: critic.rank(state, cands), reps)
    full_ms = median_ms(lambda: critic.rank(critic.observe(world, pose, goal), cands), reps)
    return {"ranking_ms": rank_ms, "ranking_with_crop_ms": full_ms}
