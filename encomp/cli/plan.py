"""``encomp plan SCENARIO --planners a,b --out DIR``: compare planners on a scenario.

Draws every planner's path (and the ``encomp`` candidates) over the φ map and
the true sight regions, and writes the numbers (length, ∫φ, ground-truth
exposure by ray casting, timings, candidate figures) as JSON.
"""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("plan", help="compare planners on a scenario: figure + JSON")
    p.add_argument("scenario", help="scenario file or shipped name (urban, forest, mixed)")
    p.add_argument("--planners", default="shortest,cover-only,phi-grid,encomp",
                   help="comma-separated registered planners (default: all four)")
    p.add_argument("--out", default="plan_out", help="output folder (default: plan_out)")
    p.add_argument("--resolution", type=float, default=0.5, help="map cell size, m (default 0.5)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--phi", choices=("oracle", "atave"), default="oracle",
                   help="φ to plan on: oracle = true sight regions of the threats (default); "
                        "atave = ATAVE's φ from a prior on the threats' positions")
    p.add_argument("--moving-threats", action="store_true",
                   help="measure exposure with patrols moving while the robot drives at 1 m/s")
    p.set_defaults(func=_run)


def _run(args) -> int:
    import json
    from pathlib import Path

    from encomp._io import write_atomic

    from encomp.errors import InputError
    from encomp.evaluation.planners import atave_phi, compare_planners, comparison_json, truth_maps
    from encomp.plots.plan import save_plan_figure
    from encomp.sim import Simulator, load_scenario
    from planners import registry

    names = [n.strip() for n in args.planners.split(",") if n.strip()]
    if not names:
        raise InputError(f"--planners: give at least one planner, got {args.planners!r}")
    for n in names:
        if n not in registry.names():
            raise InputError(f"--planners: unknown planner {n!r} (registered: {', '.join(registry.names())})")
    if not args.resolution > 0:
        raise InputError(f"--resolution must be > 0, got {args.resolution}")
    sim = Simulator(load_scenario(args.scenario), seed=args.seed)
    maps = truth_maps(sim, args.resolution, with_phi=args.phi == "oracle")
    if args.phi == "atave":
        maps = atave_phi(sim, maps)
    comp = compare_planners(sim.scenario, names, resolution_m=args.resolution, seed=args.seed,
                            moving_threats=args.moving_threats, sim=sim, maps=maps)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    png = save_plan_figure(comp, out / f"{comp.scenario}_plan.png", sim=sim)
    js = out / f"{comp.scenario}_plan.json"
    source = "truth maps, oracle phi (true sight regions)" if args.phi == "oracle" else \
        "truth maps, ATAVE phi from known-threat priors (sigma 2 m)"
    write_atomic(js, json.dumps(comparison_json(comp, maps_source=source), indent=1))
    print(f"{comp.scenario} (phi: {args.phi}): grid {comp.maps.grid.shape}, encomp best/phi-grid J = "
          f"{comp.encomp_best_over_phi_grid:.3f}, valid {comp.encomp_valid}, median pairwise Hausdorff "
          f"{comp.encomp_hausdorff_m:.1f} m")
    for n, r in comp.runs.items():
        print(f"  {n:11s} {r.status:12s} length {r.length_m:7.1f} m  ∫φ {r.phi_cost:7.1f}  "
              f"exposure {r.exposure_pct:5.1f} %  collision-free {r.collision_free}  {r.total_ms:6.1f} ms")
    print(png)
    print(js)
    return 0
