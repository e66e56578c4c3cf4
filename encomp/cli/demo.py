"""``encomp demo [--scenario NAME|FILE] [--out DIR]``."""
from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("demo", help="simulate a scenario and write a top view and a JSON summary")
    p.add_argument("--scenario", default="urban", help="shipped name or scenario file (default: urban)")
    p.add_argument("--out", default="out/demo", help="output folder (default: out/demo)")
    p.add_argument("--seed", type=int, default=None, help="run seed (default: the scenario's)")
    p.add_argument("--planner", default="encomp", help="planner the Navigator uses (default: encomp)")
    p.add_argument("--gif", action="store_true", help="also render an animation (replay.gif)")
    p.add_argument("--max-time", type=float, default=None, help="stop after this many simulated seconds")
    p.set_defaults(func=_run)


def _run(args) -> int:
    import json

    from encomp.evaluation.demo import check_demo, run_demo

    check_demo(args.scenario, args.planner, args.max_time,
               arg_names={"scenario": "--scenario", "planner": "--planner", "max_time_s": "--max-time"})
    out = run_demo(args.scenario, Path(args.out), args.seed, args.planner, args.gif, args.max_time)
    s = json.loads((out / "summary.json").read_text())
    print(f"scenario {s['scenario']} / {s['planner']}: success {s['success']} (goal {s['reached_goal']}, detected "
          f"{s['detected']}, collided {s['collided']}), time {s['time_s']:.1f} s, length {s['length_m']:.1f} m, "
          f"exposure {s['exposure_pct']:.1f} % (straight line {s['straight_line']['exposure_pct']:.1f} %), "
          f"cover {s['cover_pct']:.1f} %")
    print(f"wrote top_view.png, summary.json, run.npz (encomp replay {out / 'run.npz'} --out DIR), replay_summary.png")
    print(out.resolve())
    return 0
