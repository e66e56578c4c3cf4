"""``encomp replay RUN --out DIR``: animation, summary figure and an MCAP file of a run log."""
from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("replay", help="render a run log (GIF + summary PNG) and export it to MCAP for Foxglove")
    p.add_argument("run", help="a run log (.npz) written by 'encomp eval' or 'encomp demo'")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--stride", type=int, default=5, help="animate every N-th step (default 5)")
    p.add_argument("--no-mcap", action="store_true")
    p.add_argument("--scenario", default=None,
                   help="scenario name or file to draw instead of the one the log carries (logs from before "
                        "logs carried their scenario, when it is not found by its name)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from encomp.evaluation.log import load_run_log
    from encomp.plots.replay import render_replay

    log = load_run_log(args.run)
    files = render_replay(log, args.out, stride=args.stride, scenario=log.scenario(args.scenario))
    if not args.no_mcap:
        from encomp.evaluation.mcap_export import export_mcap

        files["mcap"] = export_mcap(log, Path(args.out) / "run.mcap")
    for k, v in files.items():
        print(f"{k}: {v}")
    return 0
