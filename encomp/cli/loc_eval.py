"""``encomp loc-eval [--seeds N] [--scan-match] [--scenarios LIST] [--sim-noise] [--no-plaza] [--json]``.

See :mod:`encomp.evaluation.loc_eval` for what is measured (sim GPS drive ATE and yaw
error, 60 s dropout growth and recovery, Plaza1 ATE, update times), seeded, medians
over seeds. ``--scan-match`` adds the courtyard drive with LiDAR scan matching
(GPS + odometry with and without the ICP factors on the same data; ~25 s a seed).
``--sim-noise`` runs the sim drives with the noise model of the simulator's sensors
(:func:`encomp.evaluation.loc_eval.sim_matched_config`) instead of the defaults.
``--scenarios urban,forest,mixed`` (or ``all``) adds the system as it runs: the
Navigator's own localization (GPS + odometry + LiDAR scan matching, its default
configuration) on a ~230 m out-and-back drive along each scenario's reference route
with a 60 s GPS dropout, beside the same Navigator with scan matching off (GPS +
odometry only); ``--scan-variants`` adds the opt-in scan-factor variants (sigmas from
the measured ICP accuracy, without and with a Huber kernel). See
:mod:`encomp.evaluation.loc_scenarios` (about 40 s a seed and world for the three default variants on a free core).
"""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("loc-eval", help="localization figures: sim GPS drive (seeds), dropout recovery, Plaza1")
    p.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 of the sim GPS drive (default 10)")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--recovery-bound", type=float, default=1.0, help="error bound of the recovery time, m")
    p.add_argument("--no-plaza", action="store_true", help="skip the Plaza1 log")
    p.add_argument("--scan-match", action="store_true",
                   help="also the courtyard drive with LiDAR scan matching (separate figure)")
    p.add_argument("--no-gps", action="store_true", help="skip the open-world GPS + odometry drive")
    p.add_argument("--plaza-steps", type=int, default=None, help="only the first N Plaza1 steps")
    p.add_argument("--sim-noise", action="store_true",
                   help="localizer noise model matched to encomp.sim's sensors (the Bayesian bound; "
                        "sim drives only, Plaza keeps its own config)")
    p.add_argument("--scenarios", default=None,
                   help="comma-separated scenario worlds (urban,forest,mixed or 'all'): the Navigator's "
                        "localization with scan matching on a route drive with a 60 s GPS dropout")
    p.add_argument("--scan-variants", action="store_true",
                   help="with --scenarios: also the opt-in scan-factor variants scan_tight, scan_tight_huber")
    p.add_argument("--variants", default=None,
                   help="with --scenarios: comma-separated localizer variants instead (names in "
                        "encomp.evaluation.loc_scenarios.VARIANTS; default scan,odom_gps,odom_gps_sim_noise)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_run)


def _run(args) -> int:
    import json
    import sys

    from encomp.evaluation.loc_eval import gps_figures, plaza_figures, scan_figures, sim_matched_config
    from encomp.errors import InputError

    if args.seeds < 1:
        raise InputError(f"--seeds must be >= 1, got {args.seeds}")
    if args.first_seed < 0:
        raise InputError(f"--first-seed must be >= 0, got {args.first_seed}")
    if not args.recovery_bound > 0:
        raise InputError(f"--recovery-bound must be > 0, got {args.recovery_bound}")
    if args.plaza_steps is not None and args.plaza_steps < 1:
        raise InputError(f"--plaza-steps must be >= 1, got {args.plaza_steps}")

    def progress(seed, fig, wall):
        if not args.json:
            print(f"seed {seed}: " + " ".join(f"{k} {v:.3f}" for k, v in fig.items()) + f" [{wall:.0f} s]",
                  flush=True)

    seeds = range(args.first_seed, args.first_seed + args.seeds)
    worlds = variants = None
    if args.scenarios is not None:  # every world and variant is checked before the first drive
        from encomp._validate import check_names
        from encomp.evaluation.loc_scenarios import DEFAULT_VARIANTS, EXTRA_VARIANTS, VARIANTS, WORLDS
        from encomp.evaluation.checks import check_scenarios

        worlds = WORLDS if args.scenarios == "all" else tuple(w.strip() for w in args.scenarios.split(",") if w.strip())
        if not worlds:
            raise InputError("--scenarios must name scenario worlds (e.g. urban,forest,mixed or all), "
                             f"got {args.scenarios!r}")
        for scn in check_scenarios("--scenarios", worlds):
            if not scn.covert_route:
                raise InputError(f"--scenarios: {scn.source}: field 'reference.covert_route': scenario "
                                 f"{scn.name!r} has no reference route to drive")
        variants = DEFAULT_VARIANTS + (EXTRA_VARIANTS if args.scan_variants else ())
        if args.variants is not None:
            names = [v.strip() for v in args.variants.split(",") if v.strip()]
            variants = tuple(VARIANTS[n] for n in check_names("--variants", names, sorted(VARIANTS), "variant"))
    elif args.scan_variants or args.variants is not None:
        raise InputError("--scan-variants and --variants need --scenarios")
    out = {}
    cfg = sim_matched_config() if args.sim_noise else None
    if not args.no_gps:
        out["gps"] = gps_figures(seeds, cfg, recovery_bound_m=args.recovery_bound, progress=progress)
    if args.scan_match:
        out["gps_scan_match"] = scan_figures(seeds, cfg, recovery_bound_m=args.recovery_bound, progress=progress)
    if worlds is not None:
        from encomp.evaluation.loc_scenarios import scenario_figures

        def sprogress(world, seed, figs, wall):
            if args.json:  # one JSON line per seed on stderr: a run cut short keeps what it measured
                print(json.dumps({"world": world, "seed": seed, "wall_s": wall, "figures": figs}), file=sys.stderr,
                      flush=True)
            else:
                for name, f in figs.items():
                    print(f"{world} seed {seed} {name}: " + " ".join(f"{k} {v:.3f}" for k, v in f.items()), flush=True)
                print(f"[{wall:.0f} s]", flush=True)

        out["scenarios"] = scenario_figures(worlds, seeds, variants, recovery_bound_m=args.recovery_bound,
                                            progress=sprogress)
    if not args.no_plaza:
        out["plaza1"] = plaza_figures(max_steps=args.plaza_steps)
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        print()
        return 0
    for name in ("gps", "gps_scan_match"):
        if name not in out:
            continue
        g = out[name]
        print(f"{name} median over {len(g['seeds'])} seeds: " + " ".join(f"{k} {v:.3f}" for k, v in g["median"].items()))
        print(f"{name} max    over {len(g['seeds'])} seeds: " + " ".join(f"{k} {v:.3f}" for k, v in g["max"].items()))
        print(f"{name} not recovered (bound {g['recovery_bound_m']} m): {g['n_unrecovered']}")
    for world, per in out.get("scenarios", {}).items():
        for name, g in per.items():
            label = "GPS + odometry only" if not g["variant"]["scan_match"] else "GPS + odometry + scan matching"
            print(f"{world} {name} ({label}) median over {len(g['seeds'])} seeds: "
                  + " ".join(f"{k} {v:.3f}" for k, v in g["median"].items()))
            print(f"{world} {name} max    over {len(g['seeds'])} seeds: "
                  + " ".join(f"{k} {v:.3f}" for k, v in g["max"].items()))
            print(f"{world} {name} not recovered (bound {g['recovery_bound_m']} m): {g['n_unrecovered']}")
    if out.get("plaza1"):
        print("plaza1: " + " ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
                                    for k, v in out["plaza1"].items()))
    return 0
