"""``encomp eval``: scenario × planner × seed in closed loop against ground truth; with
``--suite dev|report``, the worlds of the scenario families on that split
(:mod:`encomp.evaluation.suites`)."""
from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("eval", help="closed-loop evaluation with the paper's metrics (resumable)")
    p.add_argument("--scenarios", default=None,
                   help="a folder of .toml files, or comma-separated names/files (default: the bundled "
                        "forest, mixed, urban)")
    p.add_argument("--suite", default=None, metavar="dev|report",
                   help="the worlds of the scenario families on a split instead of --scenarios: world and "
                        "episode seeds from the split (dev: 0-99, report: 1000-1099)")
    p.add_argument("--families", default=None,
                   help="with --suite: comma-separated families (default: all, regression included)")
    p.add_argument("--worlds", type=int, default=None, help="with --suite: worlds per family (default 10)")
    p.add_argument("--planners", default="encomp,cover-only,phi-grid,shortest", help="comma-separated planner names")
    p.add_argument("--seeds", type=int, default=None,
                   help="number of episode seeds (default 20: 0..19; with --suite default 2, the split's first)")
    p.add_argument("--seed-offset", type=int, default=0)
    p.add_argument("--out", required=True, help="output folder (re-running resumes)")
    p.add_argument("--backend", choices=["local", "ray"], default="local")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--address", default=None, help="Ray cluster address (default: a local Ray)")
    p.add_argument("--max-time", type=float, default=None, help="cap each run's time limit, s")
    p.add_argument("--cover-radius", type=float, default=3.0, help="m from a true cover object counting as cover")
    p.add_argument("--faults", default="none",
                   help="comma-separated faults to inject, each one more grid axis: gps-dropout (GPS off 60 s), "
                        "lidar-blackout (LiDAR off 1 s), dropped-scans (20 %% lost), mpc-failure (10 %% of solves), "
                        "planner-timeout (replans over budget for 10 s); the baseline 'none' always runs too")
    p.add_argument("--perception-set", action="append", default=[], metavar="SUB.FIELD=VALUE",
                   help="override the Navigator's perception config, e.g. cover.round_max_radius_m=2.5 "
                        "(repeatable; not in the resume key: use its own --out)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--no-logs", action="store_true", help="do not write per-run replay logs")
    p.set_defaults(func=_run)


def _scenario_list(spec: str | None) -> list[str]:
    from encomp.errors import InputError

    if spec is None:
        from encomp.sim import scenario_names

        return scenario_names()
    path = Path(spec)
    if path.is_dir():
        files = sorted(str(f) for f in path.glob("*.toml"))
        if not files:
            raise InputError(f"--scenarios: folder {spec!r} holds no .toml files")
        return files
    return [s.strip() for s in spec.split(",") if s.strip()]


#: the options that carry each argument of run_grid, as error messages name them
_ARG_NAMES = {"scenarios": "--scenarios", "planners": "--planners", "seeds": "--seeds", "faults": "--faults",
              "perception_sets": "--perception-set", "backend": "--backend", "workers": "--workers",
              "max_time_s": "--max-time", "cover_radius_m": "--cover-radius"}


def _run(args) -> int:
    import json

    from encomp._io import write_atomic
    from encomp.evaluation.faults import parse_faults
    from encomp.evaluation.harness import (check_grid, markdown_table, run_grid, summarize, summarize_faults,
                                           summarize_groups)
    from encomp.errors import InputError

    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    faults = [f.strip() for f in args.faults.split(",") if f.strip()]
    worlds = None
    if args.suite is not None:
        from encomp.evaluation.suites import check_suite
        from encomp.sim.families import FAMILY_NAMES

        for opt, v in (("--scenarios", args.scenarios), ("--seed-offset", args.seed_offset or None)):
            if v is not None:
                raise InputError(f"{opt} cannot be combined with --suite (the suite's split sets the worlds and seeds)")
        families = list(FAMILY_NAMES) if args.families is None else [f.strip() for f in args.families.split(",")
                                                                     if f.strip()]
        worlds, seeds = check_suite(args.suite, families, 10 if args.worlds is None else args.worlds,
                                    2 if args.seeds is None else args.seeds,
                                    arg_names={"suite": "--suite", "families": "--families", "worlds": "--worlds",
                                               "seeds": "--seeds"})
        scenarios = None  # generated below, once everything else is checked
    else:
        for opt, v in (("--families", args.families), ("--worlds", args.worlds)):
            if v is not None:
                raise InputError(f"{opt} needs --suite dev|report")
        n = 20 if args.seeds is None else args.seeds
        if n < 1:
            raise InputError(f"--seeds must be >= 1, got {n}")
        if args.seed_offset < 0:
            raise InputError(f"--seed-offset must be >= 0, got {args.seed_offset}")
        scenarios = _scenario_list(args.scenarios)
        seeds = list(range(args.seed_offset, args.seed_offset + n))
    # every name, scenario file and setting is checked before the first run (nothing is written)
    check_grid(scenarios, planners, seeds, faults, tuple(args.perception_set), args.backend, args.workers,
               args.max_time, args.cover_radius, arg_names=_ARG_NAMES)
    faults = parse_faults(faults)
    out = Path(args.out)
    family_of = None
    if worlds is not None:
        from encomp.evaluation.suites import suite_scenarios

        scenarios, family_of = suite_scenarios(worlds, out)
    rows = run_grid(scenarios, planners, seeds, out,
                    backend=args.backend, workers=args.workers, ray_address=args.address,
                    cover_radius_m=args.cover_radius, max_time_s=args.max_time, write_logs=not args.no_logs,
                    faults=faults, perception_sets=tuple(args.perception_set))
    summ = summarize(rows)
    write_atomic(out / "summary.json", json.dumps(summ, indent=2))
    by_fault = summarize_faults(rows)
    if by_fault:
        write_atomic(out / "faults.json", json.dumps(by_fault, indent=2))
    table = markdown_table(summ, by_fault)
    write_atomic(out / "table.md", table)
    if family_of is not None:
        by_family = summarize_groups(rows, family_of)
        write_atomic(out / "families.json", json.dumps(by_family, indent=2))
        write_atomic(out / "families.md", f"Suite {args.suite}, per family (all its worlds pooled)\n\n"
                     + markdown_table(by_family))
    if not args.no_plots:
        from encomp.plots.eval import write_eval_plots

        write_eval_plots(out, [r for r in rows if (r.get("fault") or "none") == "none"], summ)
    print(table)
    if family_of is not None:
        print(f"per family: {out / 'families.md'}")
    failed = [r for r in rows if r.get("status") != "ok"]
    if failed:
        print(f"{len(failed)} run(s) failed; see 'error' in {out / 'runs.jsonl'}")
    print(out.resolve())
    return 0

