"""``encomp demo [--scenario NAME|FILE] [--out DIR]``."""
from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("demo", help="simulate a scenario and write a top view and a JSON summary")
    p.add_argument("--scenario", default="urban", help="shipped name or scenario file (default: urban)")
    p.add_argument("--out", default="out/demo", help="output folder (default: out/demo)")
    p.add_argument("--seed", type=int, default=None, help="run seed (default: the scenario's)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    import json

    from encomp.demo import run_demo

    out = run_demo(args.scenario, Path(args.out), args.seed)
    summary = json.loads((out / "summary.json").read_text())
    print(f"scenario {summary['scenario']}: reached goal {summary['reached_goal']}, time {summary['time_s']:.1f} s, "
          f"exposure {summary['exposure_pct']:.1f} %, collisions {summary['n_collisions']}, detected {summary['detected']}")
    print(f"wrote {out / 'top_view.png'} and {out / 'summary.json'}")
    print(out.resolve())
    return 0
