"""``encomp critic-eval``: critic ranking vs φ ranking on the same candidate sets (ground-truth drives; resumable) (:mod:`encomp.evaluation.critic`)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("critic-eval", help="critic ranking vs φ ranking on the same candidate sets (ground-truth drives; resumable)")
    p.add_argument("--episodes", type=int, default=10, help="seeds per scenario (0..N-1)")
    p.add_argument("--scenarios", default="urban,forest,mixed")
    p.add_argument("--critic", default=None, help="critic.json (default: the shipped one)")
    p.add_argument("--out", required=True, help="JSONL of rows (appended; finished episodes are skipped)")
    p.add_argument("--jitter-m", type=float, default=4.0)
    p.add_argument("--max-s", type=float, default=None, help="cap on each drive's simulated time, s")
    p.add_argument("--cache", default=None, help="folder for candidate sets and drive outcomes (reused across critics)")
    p.set_defaults(func=_run)


def _run(a) -> int:
    from pathlib import Path
    import json
    import time

    from encomp.evaluation.critic import run_episode, summarize
    from learned.critic import Critic, load_default_critic
    import torch

    torch.set_num_threads(1)  # batch-1 inference: one thread is fastest and leaves a core to the sim
    critic = Critic.from_checkpoint(a.critic) if a.critic else load_default_critic()
    out = Path(a.out)
    rows = [json.loads(l) for l in out.read_text().splitlines() if l.strip()] if out.exists() else []
    done = {(r["scenario"], r["seed"]) for r in rows}
    for seed in range(a.episodes):
        for name in a.scenarios.split(","):
            if (name, seed) in done:
                continue
            t0 = time.time()
            new = run_episode(name, seed, critic, a.jitter_m, max_s=a.max_s, cache=a.cache)
            for r in new:
                r["wall_s"] = round(time.time() - t0, 1)
            rows += new
            with open(out, "a") as f:
                f.writelines(json.dumps(r) + "\n" for r in new)
            print(json.dumps([{k: r.get(k) for k in ("scenario", "seed", "selector", "chosen", "exposure", "success")}
                              for r in new]), flush=True)
    summary = summarize(rows)
    from learned.checkpoint import atomic_write_text

    atomic_write_text(out.with_suffix(".summary.json"), json.dumps(summary, indent=1) + "\n")
    print(json.dumps(summary["all"], indent=1))
    return 0
