"""``encomp scenario show FILE --out PNG``: a top view of a scenario; ``encomp scenario check FILE``;
``encomp scenario generate FAMILY --seed N --out FILE.toml``: a world of a scenario family
(:mod:`encomp.sim.families`) as a scenario file."""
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
    from encomp.sim.families import FAMILY_NAMES

    gen = s.add_parser("generate", help="write a world of a scenario family (with its verified hidden route) "
                                        "as a scenario file")
    gen.add_argument("family", help=f"one of {', '.join(FAMILY_NAMES)}")
    gen.add_argument("--seed", type=int, required=True,
                     help="world seed, an int >= 0 (dev split 0-99, report split 1000-1099; regression: 0-2)")
    gen.add_argument("--out", required=True, help="output scenario file (.toml)")
    gen.set_defaults(func=_generate)


def _show(args) -> int:
    from encomp.plots.scenario import save_scenario_figure
    from encomp.sim import Simulator, load_scenario
    from encomp.sim.families import seen_at_any_time

    scn = load_scenario(args.file)
    out = args.out or f"{scn.name}.png"
    sim = Simulator(scn)
    # with patrols, also what they see over their loops (the sight at t = 0 is one moment)
    seen_any = None if all(t.is_static for t in scn.threats) else seen_at_any_time(sim)
    path = save_scenario_figure(sim, out, seen_any=seen_any)
    print(path)
    return 0


def _check(args) -> int:
    from encomp.sim import load_scenario

    s = load_scenario(args.file)
    print(f"{s.name}: {s.size_m[0]:.0f} x {s.size_m[1]:.0f} m, {len(s.objects)} objects, {len(s.threats)} threats, "
          f"terrain {s.terrain.kind}, start ({s.start.x_m:.1f}, {s.start.y_m:.1f}) -> goal ({s.goal_xy[0]:.1f}, {s.goal_xy[1]:.1f})")
    return 0


def _generate(args) -> int:
    from pathlib import Path

    from encomp.errors import InputError
    from encomp.sim import save_scenario
    from encomp.sim.families import check_family, check_world_seed, family_world

    check_family(args.family, arg="FAMILY")
    check_world_seed(args.family, args.seed, arg="--seed")
    out = Path(args.out)
    if out.suffix != ".toml":
        raise InputError(f"--out must name a .toml file, got {args.out!r}")
    fw = family_world(args.family, args.seed)
    path = save_scenario(fw.scenario, out)
    s = fw.scenario
    print(f"{s.name}: {len(s.objects)} objects, {len(s.threats)} threats, hidden route with "
          f"{len(s.covert_route)} waypoints (draw {fw.draws})")
    print(path)
    return 0
