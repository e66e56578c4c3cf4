"""``encomp perception-eval``: perception against the simulator's ground truth: cover IoU, height error, traversability (:mod:`encomp.evaluation.perception`)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("perception-eval", help="perception against the simulator's ground truth: cover IoU, height error, traversability")
    p.add_argument("--scenarios", default="urban,forest,mixed")
    p.add_argument("--scans", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="folder for figures and scores.json")
    p.add_argument("--set", action="append", default=[], metavar="SUB.FIELD=VALUE",
                    help="perception config override, e.g. cover.round_max_radius_m=2.5 (repeatable)")
    p.set_defaults(func=_run)


def _run(a) -> int:
    from dataclasses import asdict
    import json

    import numpy as np

    from encomp.evaluation.perception import evaluate_perception
    from encomp.perception import PerceptionConfig, config_with

    cfg = config_with(PerceptionConfig(), a.set)
    scores = []
    for name in a.scenarios.split(","):
        s, mm, truth = evaluate_perception(name, a.scans, seed=a.seed, config=cfg)
        scores.append(asdict(s))
        print(json.dumps(asdict(s)))
        if a.out:
            import os

            from encomp.plots.maps import save_comparison_png

            os.makedirs(a.out, exist_ok=True)
            err = np.abs(mm["height"] - truth["height_truth"])
            lab_b = np.nan_to_num(mm["cover"]) >= 0.5
            # 0 open (right), 1 false cover, 2 missed cover, 3 cover (right); NaN unseen
            lab = np.where(np.isfinite(mm["cover"]), lab_b.astype(float) + 2 * truth["footprint"] - (
                lab_b & truth["footprint"]) * 0, np.nan)
            save_comparison_png(
                [("cover (LiDAR)", mm["cover"], (0, 1, "viridis")),
                 ("0 open 1 false 2 missed 3 hit", lab, (-0.5, 3.5, "tab10_4")),
                 ("|h - h_true| (m)", err, (0, 1, "magma")),
                 ("traversable", mm["traversable"], (0, 1, "RdYlGn"))],
                mm.grid.extent_m, os.path.join(a.out, f"perception_{name}.png"),
                suptitle=f"{name}: IoU {s.cover_iou:.3f}, median |dh| {s.height_median_abs_err_m:.3f} m, "
                         f"false cover {100 * s.false_cover_rate:.2f} %")
    if a.out:
        import os

        with open(os.path.join(a.out, "scores.json"), "w") as fh:
            json.dump(scores, fh, indent=2)
    return 0
