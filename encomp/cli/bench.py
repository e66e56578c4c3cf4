"""``encomp bench [--json] [--reps N] [--stages a,b]``: stage timings (medians, ms)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("bench", help="time every stage (medians over repeated runs)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--reps", type=int, default=20, help="repetitions per figure (default 20)")
    p.add_argument("--stages", default=None, help="comma-separated subset of stages")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_run)


def _run(args) -> int:
    import json

    from encomp.bench import STAGES, run_all
    from encomp.errors import InputError

    if args.reps < 1:
        raise InputError(f"--reps must be >= 1, got {args.reps}")
    stages = args.stages.split(",") if args.stages else None
    for s in stages or []:
        if s not in STAGES:
            raise InputError(f"--stages: unknown stage {s!r} (known: {', '.join(STAGES)})")
    res = run_all(args.reps, args.seed, stages)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        for k, v in res.items():
            print(f"{k:28s} {v:10.3f}")
    return 0
