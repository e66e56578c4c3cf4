"""``encomp perception-diag``: cover IoU breakdown from cached scans (:mod:`encomp.evaluation.perception_diag`)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("perception-diag", help="cover IoU breakdown from cached scans")
    p.add_argument("--scenarios", default="urban,forest,mixed")
    p.add_argument("--cache", required=True, help="folder of the cached drives")
    p.add_argument("--round-max-radius", type=float, default=None, help="CoverConfig.round_max_radius_m")
    p.add_argument("--set", action="append", default=[], metavar="SUB.FIELD=VALUE",
                    help="override a config field, e.g. cover.cell_base_max_m=2.5 (repeatable)")
    p.set_defaults(func=_run)


def _run(a) -> int:
    import json

    from encomp.perception import config_with
    from encomp.evaluation.perception_diag import score_cached
    from encomp.perception import PerceptionConfig

    sets = list(a.set)
    if a.round_max_radius is not None:
        sets.append(f"cover.round_max_radius_m={a.round_max_radius}")
    cfg = config_with(PerceptionConfig(), sets)
    for name in a.scenarios.split(","):
        print(json.dumps(score_cached(name, a.cache, cfg)))
    return 0
