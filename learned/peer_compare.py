"""Peer check: d3rlpy's DiscreteCQL trained on our dataset, compared with our critic (layer 3).

``python -m learned.peer_compare DATASET --out FILE.json [--ours critic.json] [--steps N]``

* Same data: the transitions of :class:`learned.train.Trainer`'s training segments
  (same seed → same held-out split as the critic was evaluated on), actions snapped to
  the same 5 × 7 (v, ω) grid, the same rewards and ``done`` flags. Each goal-relabelled
  segment is one d3rlpy episode (it always ends ``done``).
* Same inputs: the observation is our network input flattened (normalized map crop +
  goal-map channel, then the robot-frame goal vector), decoded by an encoder factory
  that builds our CNN + MLP (``MapStackEncoderFactory``); d3rlpy adds the linear output
  layer, so the Q network has our architecture exactly.
* Same hyper-parameters where d3rlpy has them: γ, α, lr, batch, 2 critics, Adam,
  gradient-norm clip, the same number of gradient steps. d3rlpy differs by design:
  Huber TD loss (ours: squared), Double-DQN target with a hard target copy every
  ``target_update_interval`` (set to 1/τ = 200 steps; ours: Polyak τ = 0.005 and
  ``max_a' min_k Q̄_k``), and the conservative term on the ensemble mean (ours: per twin).
* Same metrics for both, on the held-out transitions, from ``Q_min`` (minimum over the
  two critics) over the action grid: ``td_mse`` = mean ``(Q_min(s, a) − r − γ(1 − d)
  max_a' Q_min(s', a'))²`` (online networks), ``gap`` = mean ``Q_min`` of the dataset
  action − mean ``Q_min`` over the grid (uniform random action), Spearman ρ with the
  Monte-Carlo return, and ranking agreement: Kendall τ over the 35 grid actions per state,
  top-1 agreement over the full grid and over random 16-action candidate sets.

Needs ``d3rlpy`` (a separate venv, see ``learned/README.md``); without it the module
imports but :func:`compare` raises ``ImportError`` with the reason.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

__all__ = ["compare", "metrics", "main", "d3rlpy_available"]


def d3rlpy_available() -> bool:
    try:
        import d3rlpy  # noqa: F401
    except ImportError:
        return False
    return True


def _encoder_factory_class():
    """``MapStackEncoderFactory`` (defined lazily: it subclasses d3rlpy's factory)."""
    import d3rlpy
    from d3rlpy.models.encoders import EncoderFactory, register_encoder_factory
    from d3rlpy.models.torch.encoders import Encoder

    if hasattr(_encoder_factory_class, "cls"):
        return _encoder_factory_class.cls

    class _MapStackEncoder(Encoder):
        def __init__(self, channels: int, cells: int, n_vector: int, conv_channels, hidden: int):
            super().__init__()
            self.channels, self.cells, self.n_vector = channels, cells, n_vector
            layers: list[nn.Module] = []
            cin, size = channels, cells
            for k, cout in enumerate(conv_channels):  # = learned.networks.QNetwork
                layers += [nn.Conv2d(cin, cout, kernel_size=5 if k == 0 else 3, stride=2,
                                     padding=2 if k == 0 else 1), nn.ReLU()]
                cin, size = cout, (size + 1) // 2
            self.conv = nn.Sequential(*layers, nn.Flatten())
            self.fc = nn.Sequential(nn.Linear(cin * size * size + n_vector, hidden), nn.ReLU(),
                                    nn.Linear(hidden, hidden), nn.ReLU())  # our head's hidden layer

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            n = self.channels * self.cells * self.cells
            img = x[:, :n].reshape(-1, self.channels, self.cells, self.cells)
            return self.fc(torch.cat([self.conv(img), x[:, n:]], dim=1))

    @dataclass()
    class MapStackEncoderFactory(EncoderFactory):
        channels: int = 4
        cells: int = 32
        n_vector: int = 3
        conv_channels: list = field(default_factory=lambda: [16, 32, 32])
        hidden: int = 128

        def create(self, observation_shape):
            return _MapStackEncoder(self.channels, self.cells, self.n_vector, self.conv_channels, self.hidden)

        @staticmethod
        def get_type() -> str:
            return "encomp_map_stack"

    register_encoder_factory(MapStackEncoderFactory)
    _encoder_factory_class.cls = MapStackEncoderFactory
    del d3rlpy
    return MapStackEncoderFactory


def _flat_inputs(tr, idx: np.ndarray, nxt: bool = False, chunk: int = 2048) -> np.ndarray:
    """``(len(idx), C'·n·n + 3)`` float32: our network input, flattened."""
    out = []
    for k in range(0, len(idx), chunk):
        x, vec = tr.inputs(torch.from_numpy(idx[k:k + chunk]), nxt=nxt)
        out.append(torch.cat([x.flatten(1), vec], dim=1).numpy())
    return np.concatenate(out) if out else np.zeros((0, 1), np.float32)


def _qmin_ours(critic_twin, tr, idx: np.ndarray, nxt: bool = False) -> np.ndarray:
    out = []
    with torch.no_grad():
        for k in range(0, len(idx), 1024):
            x, vec = tr.inputs(torch.from_numpy(idx[k:k + 1024]), nxt=nxt)
            q = [net.q_all(net.encode(x, vec)) for net in critic_twin.nets()]
            out.append(torch.minimum(*q).numpy())
    return np.concatenate(out).astype(np.float64)


def _qmin_peer(algo, flat: np.ndarray) -> np.ndarray:
    fwd = algo.impl._q_func_forwarder  # d3rlpy 2.8: the ensemble forwarder of the online critics
    out = []
    with torch.no_grad():
        for k in range(0, len(flat), 1024):
            out.append(fwd.compute_expected_q(torch.from_numpy(flat[k:k + 1024]), reduction="min").numpy())
    return np.concatenate(out).astype(np.float64)


def _kendall_tau(a: np.ndarray, b: np.ndarray) -> float:
    """Kendall τ-b between two score vectors (ties counted as neither)."""
    i, j = np.triu_indices(len(a), 1)
    da, db = np.sign(a[i] - a[j]), np.sign(b[i] - b[j])
    n0 = len(i)
    ta, tb = int((da == 0).sum()), int((db == 0).sum())
    den = math.sqrt((n0 - ta) * (n0 - tb))
    return float((da * db).sum() / den) if den > 0 else float("nan")


def metrics(q_s: np.ndarray, q_next: np.ndarray, a_idx: np.ndarray, reward: np.ndarray, done: np.ndarray,
            gamma: float, mc_return: np.ndarray) -> dict[str, float]:
    """Held-out figures of one critic from its ``Q_min`` over the grid at s ``(N, K)`` and s' ``(N, K)``."""
    from learned.train import _spearman

    qd = q_s[np.arange(len(a_idx)), a_idx]
    y = reward + gamma * (1.0 - done) * q_next.max(axis=1)
    return dict(td_mse=float(np.mean((qd - y) ** 2)), q_data=float(qd.mean()), q_uniform=float(q_s.mean()),
                gap=float(qd.mean() - q_s.mean()), spearman_mc=_spearman(qd, mc_return))


def agreement(q_a: np.ndarray, q_b: np.ndarray, rng: np.random.Generator, k_subset: int = 16,
              n_subsets: int = 4) -> dict[str, float]:
    """Ranking agreement of two critics over the grid actions of each state ``(N, K)``."""
    taus = [_kendall_tau(a, b) for a, b in zip(q_a, q_b)]
    top1 = float(np.mean(q_a.argmax(1) == q_b.argmax(1)))
    K = q_a.shape[1]
    hits = []
    for a, b in zip(q_a, q_b):
        for _ in range(n_subsets):
            s = rng.choice(K, size=min(k_subset, K), replace=False)
            hits.append(s[np.argmax(a[s])] == s[np.argmax(b[s])])
    return dict(kendall_tau_mean=float(np.nanmean(taus)), kendall_tau_median=float(np.nanmedian(taus)),
                top1_agreement_grid=top1, top1_agreement_16=float(np.mean(hits)),
                top1_chance_16=1.0 / min(k_subset, K), n_states=int(len(q_a)))


def compare(dataset, ours: str | os.PathLike | None = None, steps: int | None = None, seed: int | None = None,
            threads: int | None = None, progress: bool = False, wait_s: float = 0.0) -> dict:
    """Train d3rlpy DiscreteCQL like our critic and compare both on the held-out transitions.

    Args:
        dataset: path (or :class:`~learned.dataset.OfflineDataset`) the critic ``ours`` was trained on.
        ours: our critic's ``critic.json`` (default: the shipped one).
        steps, seed: default to the ones recorded in ``ours``' training metadata.
        wait_s: when ``ours`` does not exist yet (it trains side by side; give ``steps`` and
            ``seed``), train the peer first and wait up to this long for it before evaluating.
    """
    if not d3rlpy_available():
        raise ImportError("d3rlpy is not installed: create the peer venv (see learned/README.md, 'Peer')")
    import d3rlpy
    from d3rlpy.dataset import MDPDataset
    from d3rlpy.logging import NoopAdapterFactory
    from d3rlpy.optimizers import AdamFactory

    from learned.critic import DEFAULT_CHECKPOINT, Critic
    from learned.dataset import load_dataset
    from learned.train import TrainConfig, Trainer

    if threads:
        torch.set_num_threads(threads)
    from learned.spec import CQLConfig

    ours = Path(ours or DEFAULT_CHECKPOINT)
    later = not ours.exists() and wait_s > 0
    if later and (steps is None or seed is None):
        raise ValueError(f"{ours} does not exist yet: give steps and seed to train the peer first")
    critic = None if later else Critic.from_checkpoint(ours)
    meta = {} if later else critic.meta.get("training", {})
    steps = int(steps if steps is not None else meta.get("steps", 1500))
    seed = int(seed if seed is not None else meta.get("seed", 0))
    ds = dataset if not isinstance(dataset, (str, os.PathLike)) else load_dataset(dataset)
    cfg = CQLConfig() if later else critic.config  # the shipped critic uses the defaults (checked below)
    tr = Trainer(ds, cfg, TrainConfig(steps=max(steps, 1), seed=seed))
    if critic is not None:  # the critic's own normalization (Trainer computes the same from the same data)
        tr.map_mean, tr.map_std = critic.files.map_mean, critic.files.map_std
    a_idx = cfg.action_space.nearest_index(ds.action).astype(np.int64)
    train_idx = np.sort(tr.train_idx.numpy())
    # episodes = training segments, rows in order (segment rows are contiguous in the file)
    seg = ds.segment[train_idx]
    ends = np.r_[seg[1:] != seg[:-1], True]
    t0 = time.perf_counter()
    obs = _flat_inputs(tr, train_idx)
    peer_ds = MDPDataset(observations=obs, actions=a_idx[train_idx].reshape(-1, 1),
                         rewards=ds.reward[train_idx].astype(np.float32).reshape(-1, 1),
                         terminals=(ds.done[train_idx].astype(bool) | ends).astype(np.float32),
                         action_space=d3rlpy.ActionSpace.DISCRETE, action_size=len(cfg.action_space.grid()))
    prep_s = time.perf_counter() - t0
    d3rlpy.seed(seed)
    torch.manual_seed(seed)
    Factory = _encoder_factory_class()
    sp = ds.obs_spec
    algo = d3rlpy.algos.DiscreteCQLConfig(
        learning_rate=cfg.lr, batch_size=cfg.batch_size, gamma=cfg.gamma, alpha=cfg.alpha, n_critics=2,
        target_update_interval=max(1, int(round(1.0 / cfg.tau))),
        optim_factory=AdamFactory(clip_grad_norm=cfg.grad_clip),
        encoder_factory=Factory(channels=sp.n_cnn_channels, cells=sp.crop_cells, n_vector=sp.n_vector,
                                conv_channels=list(cfg.conv_channels), hidden=cfg.hidden),
    ).create(device="cpu:0")
    t0 = time.perf_counter()
    algo.fit(peer_ds, n_steps=steps, n_steps_per_epoch=steps, logger_adapter=NoopAdapterFactory(),
             show_progress=progress, save_interval=10 ** 9, experiment_name="encomp-peer", with_timestamp=False)
    train_s = time.perf_counter() - t0
    if critic is None:
        t_end = time.monotonic() + wait_s
        while not ours.exists() and time.monotonic() < t_end:
            time.sleep(10.0)
        critic = Critic.from_checkpoint(ours)
        if critic.config != cfg or critic.meta.get("training", {}).get("seed", seed) != seed:
            raise ValueError(f"{ours}: trained with another CQLConfig or seed than the peer")
        if not (torch.allclose(critic.files.map_mean, tr.map_mean) and torch.allclose(critic.files.map_std, tr.map_std)):
            raise ValueError(f"{ours}: normalization differs from the dataset's (another dataset?)")
    hold = tr.hold_idx.numpy()
    r, d, mc = ds.reward[hold].astype(np.float64), ds.done[hold].astype(np.float64), ds.mc_return[hold]
    q_ours, q_ours_n = _qmin_ours(critic.twin, tr, hold), _qmin_ours(critic.twin, tr, hold, nxt=True)
    q_peer, q_peer_n = _qmin_peer(algo, _flat_inputs(tr, hold)), _qmin_peer(algo, _flat_inputs(tr, hold, nxt=True))
    rng = np.random.default_rng(seed)
    return dict(
        dataset=str(getattr(dataset, "name", dataset)), ours=str(ours), steps=steps, seed=seed,
        n_train=int(len(train_idx)), n_heldout=int(len(hold)), n_episodes=int(ends.sum()),
        torch_threads=torch.get_num_threads(), d3rlpy_version=d3rlpy.__version__,
        peer_config=dict(algo="DiscreteCQL", lr=cfg.lr, batch_size=cfg.batch_size, gamma=cfg.gamma, alpha=cfg.alpha,
                         n_critics=2, target_update_interval=max(1, int(round(1.0 / cfg.tau))),
                         clip_grad_norm=cfg.grad_clip, td_loss="huber (d3rlpy)", target="double-DQN, min over critics"),
        peer_wall_s=dict(prepare=round(prep_s, 1), train=round(train_s, 1)),
        ours_metrics=metrics(q_ours, q_ours_n, a_idx[hold], r, d, cfg.gamma, mc),
        peer_metrics=metrics(q_peer, q_peer_n, a_idx[hold], r, d, cfg.gamma, mc),
        agreement=agreement(q_ours, q_peer, rng),
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m learned.peer_compare", description=__doc__.split("\n")[0])
    ap.add_argument("dataset", help="HDF5 dataset the critic was trained on")
    ap.add_argument("--out", required=True, help="JSON result (written atomically)")
    ap.add_argument("--ours", default=None, help="our critic.json (default: the shipped critic)")
    ap.add_argument("--steps", type=int, default=None, help="gradient steps (default: as the critic)")
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--progress", action="store_true")
    ap.add_argument("--wait-s", type=float, default=0.0,
                    help="train the peer while --ours is still training; wait this long for it")
    a = ap.parse_args(argv)
    res = compare(a.dataset, a.ours, a.steps, a.seed, a.threads, a.progress, a.wait_s)
    from learned.checkpoint import atomic_write_text

    atomic_write_text(Path(a.out), json.dumps(res, indent=1) + "\n")
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
