"""Critic figures: ranking 16 candidate paths with the shipped critic (CPU)."""
from __future__ import annotations

import numpy as np

from encomp.bench import median_ms


def run(reps: int, rng: np.random.Generator) -> dict[str, float]:
    """``ranking_ms``: one intra-op thread (batch-1 inference is fastest so, and it leaves the
    other core to the rest of the control loop); training steps use torch's default."""
    import torch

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
    n_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        rank_ms = median_ms(lambda: critic.rank(state, cands), reps)
        full_ms = median_ms(lambda: critic.rank(critic.observe(world, pose, goal), cands), reps)
    finally:
        torch.set_num_threads(n_threads)
    out = {"ranking_ms": rank_ms, "ranking_with_crop_ms": full_ms}
    out.update(run_train_step(reps, rng))
    return out


def run_train_step(reps: int, rng: np.random.Generator) -> dict[str, float]:
    """Median time of one batch-256 CQL step (forward, backward, Adam, Polyak), both action modes."""
    from learned.dataset import BuildConfig, build_dataset
    from learned.spec import CQLConfig
    from learned.synthetic import synthetic_logs
    from learned.train import TrainConfig, Trainer

    ds = build_dataset(synthetic_logs(1, seed=int(rng.integers(1 << 30)), n_steps=120), BuildConfig(segments_per_log=20),
                       np.random.default_rng(0))
    out = {}
    for mode in ("continuous", "discrete"):
        tr = Trainer(ds, CQLConfig(action_mode=mode), TrainConfig(steps=10))
        out[f"cql_step_{mode}_ms"] = median_ms(tr.train_step, max(3, min(reps, 10)), warmup=2)
    return out
