"""``encomp atave show SCENARIO --out PNG``, ``encomp atave scaling``, ``encomp atave validate``.

``show`` builds the ATAVE inputs from the simulator's ground truth (not from a
LiDAR scan): ``height`` = :meth:`World.height_truth` (true max surface per
cell), ``ground`` = the true terrain, ``underside`` = the trees' canopy
undersides, ``cover`` = the true footprint fraction of cover objects (trunks,
not canopies), ``goal_dist`` = distance to the goal normalized over the map; the
belief prior is the scenario's threats at t = 0 with ``--sigma`` position
uncertainty. It draws belief, τ and φ with the scenario's direct and covert
routes, and prints the exposure cost ∫φ ds of each route (φ integrated along it, m).
"""
from __future__ import annotations

import numpy as np


def register(sub) -> None:
    p = sub.add_parser("atave", help="ATAVE threat maps: show, scaling table, validation")
    s = p.add_subparsers(dest="atave_cmd", metavar="ACTION")
    s.required = True
    show = s.add_parser("show", help="draw belief, τ and φ for a scenario (PNG)")
    show.add_argument("scenario", help="scenario file or shipped name (urban, forest, mixed)")
    show.add_argument("--out", default=None, help="output PNG (default: atave-<name>.png)")
    show.add_argument("--resolution", type=float, default=0.5, help="grid cell size, m (default 0.5)")
    show.add_argument("--sigma", type=float, default=2.0, help="prior position std of known threats, m")
    show.add_argument("--vantage", type=int, default=8, help="max vantage points (default 8)")
    show.set_defaults(func=_show)
    sc = s.add_parser("scaling", help="full-φ time for 100²…400² cells × 1…32 vantage points")
    sc.add_argument("--reps", type=int, default=10)
    sc.set_defaults(func=_scaling)
    va = s.add_parser("validate", help="agreement with the simulator's ray-cast truth and whitebox on a real DEM")
    va.add_argument("--resolution", type=float, default=0.5)
    va.add_argument("--no-dem", action="store_true", help="skip the whitebox-workflows DEM comparison")
    va.set_defaults(func=_validate)


def _show(args) -> int:
    from encomp.atave import AtaveConfig, assess
    from encomp.evaluation.atave import scenario_inputs
    from encomp.geometry import densify_polyline
    from encomp.errors import InputError
    from encomp.plots.atave import save_atave_figure

    if isinstance(args.vantage, bool) or args.vantage < 1:  # checked before the scenario is built
        raise InputError(f"--vantage must be >= 1, got {args.vantage}")
    sim, g, maps, belief, routes = scenario_inputs(args.scenario, args.resolution, args.sigma)
    cfg = AtaveConfig(max_vantage_points=args.vantage, max_range_m=max(t.range_m for t in sim.scenario.threats),
                      eye_height_m=float(np.mean([t.eye_height_m for t in sim.scenario.threats])),
                      target_height_m=sim.config.robot.height_m)
    field = assess(maps, belief.p, None, cfg)
    phi = maps.with_layers(phi=field.phi)
    costs = []
    for label, xy, _ in routes:
        d = densify_polyline(xy, 0.25)
        mid, ds = 0.5 * (d[1:] + d[:-1]), np.hypot(*np.diff(d, axis=0).T)
        costs.append(f"{label} ∫φ ds={float(np.nansum(phi.sample('phi', mid) * ds)):.1f} m")
    out = args.out or f"atave-{sim.scenario.name}.png"
    txy, _, _ = sim.threat_states(0.0)
    path = save_atave_figure(out, g, field.belief, field.tau, field.phi, vantage_xy=field.vantage.xy_m,
                             threats_xy=txy, routes=[(lb, xy, c) for lb, xy, c in routes], height=None,
                             title=f"ATAVE on {sim.scenario.name} (true height map; {len(field.vantage.weight)} "
                                   f"vantage points; exposure along the routes: {', '.join(costs)})")
    print(path)
    for c in costs:
        print(c)
    return 0


def _scaling(args) -> int:
    from encomp.bench.atave import scaling_table
    from encomp.errors import InputError

    if args.reps < 1:
        raise InputError(f"--reps must be >= 1, got {args.reps}")
    rows = scaling_table(reps=args.reps)
    vps = sorted({r["vantage_points"] for r in rows})
    print("full φ, ms: median / min over reps (0.5 m cells, 50 m range, 100-step trajectory); (n) = vantage points used")
    print("| cells | " + " | ".join(f"{m} vp" for m in vps) + " |")
    print("|---" * (len(vps) + 1) + "|")
    for n in sorted({r["side"] for r in rows}):
        cells = [f"{r['median_ms']:.1f} / {r['min_ms']:.1f} ({r['used']})" for r in rows if r["side"] == n]
        print(f"| {n}² | " + " | ".join(cells) + " |")
    return 0


def _validate(args) -> int:
    from encomp.evaluation.atave import dem_iou, find_lidar_dem, truth_agreement

    for s in ("urban", "forest", "mixed"):
        for under in (True, False):
            r = truth_agreement(s, args.resolution, use_underside=under)
            print(f"{s:7s} underside={'yes' if under else 'no '}  agreement {r['agreement']:.4f}  "
                  f"precision {r['precision']:.4f}  recall {r['recall']:.4f}  cells {int(r['cells'])}")
    if not args.no_dem:
        if find_lidar_dem() is None:
            print("DEM: skipped (PyPI package 'lidar' not installed)")
        else:
            for method, rays in (("sweep", 1), ("sweep", 2), ("exact", 1)):
                r = dem_iou(20, 0, method=method, sampling="linear", rays_per_cell=rays)
                print(f"DEM {method} rays={rays}: IoU mean {r['iou_mean']:.4f} min {r['iou_min']:.4f}  "
                      f"agreement {r['agreement_mean']:.4f} ({int(r['observers'])} observers)")
    return 0
