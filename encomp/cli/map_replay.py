"""``encomp map-replay``: a run's fused map at the navigation poses vs at the true poses, against ground truth (:mod:`encomp.evaluation.map_replay`)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("map-replay", help="a run's fused map at the navigation poses vs at the true poses, against ground truth")
    p.add_argument("run", help="a run log (.npz) written by 'encomp eval'")
    p.add_argument("--at", type=float, default=None, help="score the map fused up to this time, s (default: end)")
    p.add_argument("--every", type=int, default=2, help="fuse every N-th step (the Navigator's perceive_every)")
    p.add_argument("--scenario", default=None, help="scenario name or file (default: the one the log carries)")
    p.add_argument("--set", action="append", default=[], metavar="SUB.FIELD=VALUE",
                    help="perception config override (repeatable), as the run had them")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_run)


def _run(a) -> int:
    import json

    from encomp.evaluation.log import load_run_log
    from encomp.evaluation.map_replay import replay_map
    from encomp.perception import config_with
    from encomp.perception import PerceptionConfig

    log = load_run_log(a.run)
    scn = log.scenario(a.scenario)
    cfg = config_with(PerceptionConfig(), a.set)
    res = {p: replay_map(log, scn, cfg, p, a.at, a.every) for p in ("truth", "estimate")}
    if a.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"{a.run}  t = {res['truth']['t_s']:.1f} s, {res['truth']['n_scans']} scans")
    print("| poses | falsely blocked free cells (rate) | traversable in solids | cover IoU | false cover cells |")
    print("|---|---|---|---|---|")
    for p, r in res.items():
        print(f"| {p} | {r['blocked_free']} ({100 * r['blocked_free_rate']:.2f} %) | {r['free_in_solid']} | "
              f"{r['cover_iou']:.3f} | {r['false_cover_cells']} |")
    return 0
