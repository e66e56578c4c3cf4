"""Benchmark suites: the worlds of the scenario families on a split, as scenario files for the
harness (top layer).

A suite is a split (``dev`` or ``report``, :data:`encomp.sim.families.SPLITS`), a set of
families and a number of worlds per family: world seeds from the split
(:func:`encomp.sim.families.suite_worlds`), episode seeds from the split too
(:func:`encomp.sim.families.split_seeds`).

The harness takes scenario names or files, so each generated world is written once to
``OUT/worlds/<family>-<seed>.toml`` and handed to it as that file (the ``regression``
family's worlds are the bundled names). Files rather than in-memory scenarios: the
harness, its process pool and Ray tasks stay as they are (they load a scenario by its
path, nothing to pickle), the resume key's scenario is the file's stem, unique per world
(``terrain-1003|encomp|1000``), and every world of a run can be looked at or run again on
its own (``encomp scenario show``, ``encomp eval --scenarios``).

Resuming an ``OUT`` regenerates each world and compares it with the file there: a world
that differs (the generator changed since those rows were run) is an :class:`InputError`
before any run, rather than rows of two different worlds under one name.
"""
from __future__ import annotations

from pathlib import Path

from encomp.errors import EncompError, InputError

__all__ = ["check_suite", "suite_scenarios"]


def check_suite(suite, families, n_worlds, n_seeds, arg_names: dict | None = None) -> tuple[list, list[int]]:
    """Check a suite's arguments without generating anything: ``(worlds, episode seeds)``,
    ``worlds`` as ``(family, world seed)`` pairs.

    ``arg_names`` maps ``suite``, ``families``, ``worlds``, ``seeds`` to the names the messages
    show (e.g. ``--families``). Raises :class:`InputError` naming the argument and the value
    (an unknown split or family, a count outside [1, 100])."""
    from encomp.sim.families import SPLITS, split_seeds, suite_worlds

    arg = {"suite": "suite", "families": "families", "worlds": "worlds", "seeds": "seeds", **(arg_names or {})}
    if suite not in SPLITS:
        raise InputError(f"{arg['suite']}: unknown split {suite!r} (known: {', '.join(SPLITS)})")
    n = len(SPLITS[suite])
    for name, v in (("worlds", n_worlds), ("seeds", n_seeds)):
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= n:
            raise InputError(f"{arg[name]} must be an int in [1, {n}] (the size of split {suite!r}), got {v!r}")
    worlds = suite_worlds(suite, families, n_worlds, arg=arg["families"])
    return worlds, split_seeds(suite, n_seeds, arg=arg["suite"])


def suite_scenarios(worlds, out_dir: str | Path, progress: bool = True) -> tuple[list[str], dict[str, str]]:
    """Generate the suite's worlds into ``out_dir/worlds`` (see the module docstring) and return
    ``(scenario specs for the harness, {scenario name: family})``.

    Raises:
        InputError: a world file in ``out_dir/worlds`` differs from the world generated now.
        ScenarioError: a family found no world with a verified hidden route.
    """
    from tqdm import tqdm

    from encomp.sim import parse_scenario_text, save_scenario
    from encomp.sim.families import generate_family, world_name

    folder = Path(out_dir) / "worlds"
    specs, family_of = [], {}
    for family, seed in tqdm(worlds, desc="worlds", unit="world", disable=not progress):
        name = world_name(family, seed)
        family_of[name] = family
        if family == "regression":
            specs.append(name)
            continue
        scn = generate_family(family, seed)
        path = folder / f"{name}.toml"
        if path.exists():
            try:
                old = parse_scenario_text(path.read_text(), source=scn.source)
            except EncompError as exc:  # an unreadable file is as stale as a different one
                old = exc
            if old != scn:
                raise InputError(f"{path}: differs from world {name!r} as generated now (the generator or its "
                                 f"config changed since the rows in {Path(out_dir) / 'runs.jsonl'} were run); "
                                 f"evaluate into a fresh --out")
        else:
            save_scenario(scn, path)
        specs.append(str(path))
    return specs, family_of
