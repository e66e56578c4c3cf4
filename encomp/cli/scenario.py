"""``encomp scenario show FILE --out PNG``: a top view of a scenario."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("scenario", help="inspect scenario files")
    s = p.add_subparsers(dest="scenario_cmd", metavar="ACTION")
    s.required = True
    show = s.add_parser("show", help="draw a scenario's top view: objects, terrain, sight regions, start, goal")
    show.add_argument("file", help="scenario file or shipped name (urban, forest, mixed)")
    show.add_argument("--out", default=None, help="output PNG (default: <name>.png)")
    show.set_defaults(func=_show)
    chk = s.add_parser("check", help="validate a scenario file and print a summary")
    chk.add_argument("file")
    chk.set_defaults(func=_check)


def _show(args) -> int:
    from encomp.plots.scenario import save_scenario_figure
    from encomp.sim import Simulator, load_scenario

    scn = load_scenario(args.file)
    out = args.out or f"{scn.name}.png"
    path = save_scenario_figure(Simulator(scn), out)
    print(path)
    return 0


def _check(args) -> int:
    from encomp.sim import load_scenario

    s = load_scenario(args.file)
    print(f"{s.name}: {s.size_m[0]:.0f} x {s.size_m[1]:.0f} m, {len(s.objects)} objects, {len(s.threats)} threats, "
          f"terrain {s.terrain.kind}, start ({s.start.x_m:.1f}, {s.start.y_m:.1f}) -> goal ({s.goal_xy[0]:.1f}, {s.goal_xy[1]:.1f})")
    return 0
