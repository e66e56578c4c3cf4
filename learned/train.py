"""CQL training loop: progress bar, CSV scalars, periodic atomic checkpoints, resume (layer 3).

``train(dataset, out_dir)`` resumes from ``out_dir/latest.json`` when present
(after ``kill -9`` it continues from the last checkpoint; steps after it are
redone, so a resumed run ends with the same weights as an uninterrupted one).
Outputs in ``out_dir``: ``scalars.csv``, ``ckpt-*/``, ``latest.json`` and the
final ``critic.safetensors`` + ``critic.json``.
"""
from __future__ import annotations

import copy
import csv
import io
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from encomp._validate import check_fields, in_range, positive_int
from encomp.errors import ConfigError

from learned.checkpoint import atomic_write_text, load_training_state, save_critic, save_training_state
from learned.cql import cql_regularizer, logsumexp_discrete, logsumexp_sampled, td_target
from learned.dataset import OfflineDataset, load_dataset
from learned.networks import TwinQ, build_inputs
from learned.spec import CQLConfig

__all__ = ["TrainConfig", "TrainResult", "Trainer", "train", "CSV_FIELDS"]

CSV_FIELDS = ("step", "wall_s", "loss", "td", "reg", "q_data", "q_random",
              "eval_td", "eval_gap", "eval_spearman")


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 5000
    seed: int = 0
    ckpt_every: int = 500
    log_every: int = 50
    eval_every: int = 500
    holdout_fraction: float = 0.1
    eval_max: int = 2048
    keep_last: int = 2

    def __post_init__(self) -> None:
        check_fields(self, steps=positive_int, ckpt_every=positive_int, log_every=positive_int,
                     eval_every=positive_int, holdout_fraction=(in_range, 0.0, 0.9), eval_max=positive_int,
                     keep_last=positive_int)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ConfigError(f"TrainConfig.seed must be an int, got {self.seed!r}")


@dataclass(frozen=True)
class TrainResult:
    critic_json: Path
    steps: int
    wall_s: float
    resumed_from: int
    final_eval: dict[str, float]


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) < 3:
        return float("nan")
    ra = np.argsort(np.argsort(a)).astype(float)
    rb = np.argsort(np.argsort(b)).astype(float)
    ra -= ra.mean()
    rb -= rb.mean()
    den = math.sqrt(float((ra ** 2).sum() * (rb ** 2).sum()))
    return float((ra * rb).sum() / den) if den > 0 else float("nan")


class Trainer:
    """Holds data tensors, the twin and target networks and the optimizer."""

    def __init__(self, ds: OfflineDataset, cfg: CQLConfig, tcfg: TrainConfig):
        self.ds, self.cfg, self.tcfg = ds, cfg, tcfg
        self.spec = ds.obs_spec
        torch.manual_seed(tcfg.seed)  # network init (entry point seeding)
        segs = np.unique(ds.segment)
        perm = np.random.default_rng(tcfg.seed).permutation(segs)
        n_hold = int(round(tcfg.holdout_fraction * len(segs)))
        held = np.isin(ds.segment, perm[:n_hold])
        self.train_idx = torch.from_numpy(np.nonzero(~held)[0])
        hold = np.nonzero(held)[0]
        self.hold_idx = torch.from_numpy(hold[:: max(1, len(hold) // tcfg.eval_max)][: tcfg.eval_max])
        if len(self.train_idx) == 0:
            raise ConfigError("TrainConfig.holdout_fraction leaves no training transitions")
        m = ds.maps.astype(np.float32)
        sub = m[:: max(1, len(m) // 4096)]
        self.map_mean = torch.from_numpy(sub.mean(axis=(0, 2, 3)))
        self.map_std = torch.from_numpy(np.maximum(sub.std(axis=(0, 2, 3)), 1e-3))
        self.maps = torch.from_numpy(ds.maps)
        self.frame = torch.from_numpy(ds.frame)
        self.next_frame = torch.from_numpy(ds.next_frame)
        self.action = torch.from_numpy(ds.action.astype(np.float32))
        self.a_norm = cfg.action_space.normalize(self.action).float()
        self.a_index = torch.from_numpy(cfg.action_space.nearest_index(ds.action))
        self.reward = torch.from_numpy(ds.reward.astype(np.float32))
        self.done = torch.from_numpy(ds.done.astype(np.float32))
        self.goal_r = torch.from_numpy(ds.goal_r.astype(np.float32))
        self.next_goal_r = torch.from_numpy(ds.next_goal_r.astype(np.float32))
        self.mc = ds.mc_return
        grid = cfg.action_space.grid()
        self.grid_norm = cfg.action_space.normalize(torch.from_numpy(grid)).float()
        self.twin = TwinQ(self.spec, cfg)
        self.target = copy.deepcopy(self.twin)
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.optim = torch.optim.Adam(self.twin.parameters(), lr=cfg.lr)
        self.gen = torch.Generator().manual_seed(tcfg.seed)
        self.step = 0

    # -- pieces ---------------------------------------------------------------------
    def inputs(self, idx: torch.Tensor, nxt: bool = False):
        fr = (self.next_frame if nxt else self.frame)[idx]
        g = (self.next_goal_r if nxt else self.goal_r)[idx]
        return build_inputs(self.maps[fr], g, self.spec, self.map_mean, self.map_std)

    def _q_grid(self, net, z):
        B = z.shape[0]
        if self.cfg.action_mode == "continuous":
            return net.q(z, self.grid_norm.unsqueeze(0).expand(B, -1, -1))
        return net.q_all(z)

    def _q_data(self, net, z, idx):
        if self.cfg.action_mode == "continuous":
            return net.q(z, self.a_norm[idx].unsqueeze(1)).squeeze(1)
        return net.q(z, a_index=self.a_index[idx].unsqueeze(1)).squeeze(1)

    def _q_uniform(self, net, z, u):
        """Q at uniform random actions ``u`` (B, N, 2) in normalized units (discrete: snapped)."""
        if self.cfg.action_mode == "continuous":
            return net.q(z, u)
        g = self.grid_norm
        idx = torch.cdist(u, g.unsqueeze(0).expand(u.shape[0], -1, -1)).argmin(dim=2)
        return net.q(z, a_index=idx)

    def losses(self, idx: torch.Tensor, u: torch.Tensor | None = None):
        """CQL loss on transitions ``idx``; returns (loss tensor, dict of floats, per-twin q)."""
        cfg = self.cfg
        x, vec = self.inputs(idx)
        with torch.no_grad():
            xn, vecn = self.inputs(idx, nxt=True)
            qn = torch.minimum(*(self._q_grid(t, t.encode(xn, vecn)) for t in self.target.nets()))
            y = td_target(self.reward[idx], self.done[idx], qn, cfg.gamma)
        B = len(idx)
        if u is None:
            u = torch.rand(B, cfg.n_sampled_actions, 2, generator=self.gen) * 2.0 - 1.0
        td_sum, reg_sum = 0.0, 0.0
        q_d, q_u = [], []
        for net in self.twin.nets():
            z = net.encode(x, vec)
            qd = self._q_data(net, z, idx)
            if cfg.action_mode == "continuous":
                qs = net.q(z, u)
                lse = logsumexp_sampled(qs, -math.log(cfg.action_space.volume))
            else:
                qa = net.q_all(z)
                lse = logsumexp_discrete(qa)
                qs = self._q_uniform(net, z, u)
            td_sum = td_sum + ((qd - y) ** 2).mean()
            reg_sum = reg_sum + cql_regularizer(lse, qd)
            q_d.append(qd)
            q_u.append(qs)
        loss = td_sum + cfg.alpha * reg_sum
        qmin_d = torch.minimum(*q_d).detach()
        qmin_u = torch.minimum(*q_u).detach()
        stats = dict(loss=float(loss.detach()), td=float(td_sum.detach()) / 2, reg=float(reg_sum.detach()) / 2,
                     q_data=float(qmin_d.mean()), q_random=float(qmin_u.mean()))
        return loss, stats, qmin_d

    def train_step(self) -> dict[str, float]:
        idx = self.train_idx[torch.randint(len(self.train_idx), (self.cfg.batch_size,), generator=self.gen)]
        loss, stats, _ = self.losses(idx)
        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.twin.parameters(), self.cfg.grad_clip)
        self.optim.step()
        with torch.no_grad():
            for p, pt in zip(self.twin.parameters(), self.target.parameters()):
                pt.mul_(1.0 - self.cfg.tau).add_(p, alpha=self.cfg.tau)
        self.step += 1
        return stats

    @torch.no_grad()
    def evaluate(self) -> dict[str, float]:
        """Held-out: TD error, conservatism gap (Q of data actions − Q of uniform actions), ρ(Q, MC return)."""
        idx = self.hold_idx if len(self.hold_idx) else self.train_idx[:512]
        g = torch.Generator().manual_seed(12345)  # fixed probes: evaluation never touches the training RNG
        out = {"eval_td": 0.0, "eval_gap": 0.0}
        qs = []
        for chunk in torch.split(idx, 512):
            u = torch.rand(len(chunk), 16, 2, generator=g) * 2.0 - 1.0
            _, st, qd = self.losses(chunk, u)
            w = len(chunk) / len(idx)
            out["eval_td"] += st["td"] * w
            out["eval_gap"] += (st["q_data"] - st["q_random"]) * w
            qs.append(qd.numpy())
        out["eval_spearman"] = _spearman(np.concatenate(qs), self.mc[idx.numpy()])
        return out


def _open_csv(path: Path, resume_step: int):
    """Open scalars.csv for appending; on resume, drop rows after the checkpoint (atomic rewrite)."""
    rows = []
    if path.exists() and resume_step > 0:
        with open(path, newline="") as f:
            for r in csv.DictReader(f):
                try:
                    if int(r["step"]) <= resume_step:
                        rows.append(r)
                except (KeyError, ValueError, TypeError):
                    continue
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_FIELDS)
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in CSV_FIELDS})
    atomic_write_text(path, buf.getvalue())
    f = open(path, "a", newline="")
    return f, csv.DictWriter(f, fieldnames=CSV_FIELDS)


def train(dataset: str | os.PathLike | OfflineDataset, out_dir: str | os.PathLike,
          cfg: CQLConfig = CQLConfig(), tcfg: TrainConfig = TrainConfig(), progress: bool = True,
          command: str = "", stop_after: int | None = None) -> TrainResult:
    """Train the twin-Q CQL critic; resume from ``out_dir`` if it holds a checkpoint.

    Args:
        stop_after: return after this many steps of this call (tests); ``None`` runs to ``tcfg.steps``.
    """
    ds = dataset if isinstance(dataset, OfflineDataset) else load_dataset(dataset)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tr = Trainer(ds, cfg, tcfg)
    meta = load_training_state(out, tr.twin, tr.target, tr.optim, tr.gen)
    resumed_from = 0
    wall_before = 0.0
    if meta is not None:
        if meta.get("cql_config") != cfg.to_dict():
            raise ConfigError(f"{out}: checkpoint was trained with a different CQLConfig; use a new --out")
        tr.step = resumed_from = int(meta["step"])
        wall_before = float(meta.get("wall_s", 0.0))
    fcsv, writer = _open_csv(out / "scalars.csv", resumed_from)
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=tcfg.steps, initial=tr.step, desc="cql", unit="step", dynamic_ncols=True)
    last_eval: dict[str, float] = {}
    ckpt_meta = dict(cql_config=cfg.to_dict(), train_config=asdict(tcfg), dataset=str(getattr(dataset, "name", dataset)))
    n_this = 0
    try:
        while tr.step < tcfg.steps and (stop_after is None or n_this < stop_after):
            stats = tr.train_step()
            n_this += 1
            row: dict[str, Any] = {}
            if tr.step % tcfg.eval_every == 0 or tr.step == tcfg.steps:
                last_eval = tr.evaluate()
                row.update(last_eval)
            if tr.step % tcfg.log_every == 0 or row:
                row.update(stats, step=tr.step, wall_s=round(wall_before + time.perf_counter() - t0, 3))
                writer.writerow({k: row.get(k, "") for k in CSV_FIELDS})
                fcsv.flush()
            if bar is not None:
                bar.update(1)
                if tr.step % tcfg.log_every == 0:
                    bar.set_postfix(loss=f"{stats['loss']:.3f}", gap=f"{stats['q_data'] - stats['q_random']:.2f}")
            if tr.step % tcfg.ckpt_every == 0 or tr.step == tcfg.steps:
                fcsv.flush()
                save_training_state(out, tr.step, tr.twin, tr.target, tr.optim, tr.gen,
                                    dict(ckpt_meta, wall_s=wall_before + time.perf_counter() - t0),
                                    keep_last=tcfg.keep_last)
    finally:
        fcsv.close()
        if bar is not None:
            bar.close()
    if not last_eval:  # resumed at (or past) the last step: evaluate what is saved
        last_eval = tr.evaluate()
    wall = wall_before + time.perf_counter() - t0
    training = dict(command=command, seed=tcfg.seed, steps=tr.step, dataset=ckpt_meta["dataset"],
                    n_transitions=len(ds), n_frames=int(len(ds.maps)), n_train=int(len(tr.train_idx)),
                    n_heldout=int(len(tr.hold_idx)), wall_s=round(wall, 1), torch_threads=torch.get_num_threads(),
                    final_eval=last_eval, dataset_attrs={k: ds.attrs.get(k) for k in ("source", "n_logs", "created_utc")
                                                         if k in ds.attrs})
    cj = save_critic(out / "critic", tr.twin, tr.spec, cfg, tr.map_mean.tolist(), tr.map_std.tolist(), training)
    return TrainResult(cj, tr.step, wall, resumed_from, last_eval)
