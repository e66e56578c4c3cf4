"""``encomp train DATASET --out DIR``: train the CQL critic (top layer)."""
from __future__ import annotations

import argparse
import shlex
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the CQL critic on an offline dataset (resumes from --out)",
                       description="Train twin-Q CQL on an HDF5 dataset from `encomp dataset build`. "
                                   "Rerunning with the same --out resumes from its last checkpoint.")
    p.add_argument("dataset", help="HDF5 dataset file")
    p.add_argument("--out", required=True, help="output directory (checkpoints, scalars.csv, critic.json)")
    p.add_argument("--steps", type=int, default=5000, help="gradient steps (default 5000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch-size", type=int, default=256, help="paper: 256")
    p.add_argument("--lr", type=float, default=1e-4, help="paper: 1e-4")
    p.add_argument("--gamma", type=float, default=0.95, help="paper: 0.95")
    p.add_argument("--alpha", type=float, default=0.2, help="CQL regularizer weight (paper: 0.2)")
    p.add_argument("--action-mode", choices=("continuous", "discrete"), default="discrete",
                   help="discrete (default: measured better, see learned.spec.CQLConfig) or continuous")
    p.add_argument("--hidden", type=int, default=128)
    p.add_argument("--ckpt-every", type=int, default=500)
    p.add_argument("--eval-every", type=int, default=500)
    p.add_argument("--log-every", type=int, default=50)
    p.add_argument("--threads", type=int, default=None, help="torch intra-op threads")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from encomp.errors import InputError

    if args.threads is not None and args.threads < 1:
        raise InputError(f"--threads must be >= 1, got {args.threads}")
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise InputError(f"--out {args.out!r} is a file; give the folder for checkpoints and the critic")
    import torch

    from learned.spec import CQLConfig
    from learned.train import TrainConfig, train

    if args.threads:
        torch.set_num_threads(args.threads)
    cfg = CQLConfig(lr=args.lr, batch_size=args.batch_size, gamma=args.gamma, alpha=args.alpha,
                    action_mode=args.action_mode, hidden=args.hidden)
    tcfg = TrainConfig(steps=args.steps, seed=args.seed, ckpt_every=args.ckpt_every, eval_every=args.eval_every,
                       log_every=args.log_every)
    cmd = "encomp " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["train"] else ""
    r = train(args.dataset, args.out, cfg, tcfg, progress=not args.no_progress, command=cmd)
    ev = ", ".join(f"{k}={v:.4g}" for k, v in r.final_eval.items())
    print(f"trained {r.steps} steps (resumed from {r.resumed_from}) in {r.wall_s:.1f} s; {ev}")
    print(f"critic: {r.critic_json}")
    return 0
