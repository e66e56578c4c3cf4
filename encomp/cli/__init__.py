"""The ``encomp`` command line (top layer).

Each subcommand lives in its own module under ``encomp.cli`` exposing
``register(subparsers)``; the module sets ``func`` on its parser. Modules are
discovered: adding ``encomp/cli/<name>.py`` adds the command (``_ORDER`` only
sets the order in ``--help``).
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from encomp.errors import EncompError

_ORDER = ["demo", "plan", "eval", "replay", "scenario", "maps", "atave", "dataset", "train", "bench"]


def _commands() -> list[str]:
    import encomp.cli as pkg

    found = [m.name for m in pkgutil.iter_modules(pkg.__path__) if not m.name.startswith("_")]
    return [n for n in _ORDER if n in found] + sorted(n for n in found if n not in _ORDER)


def build_parser() -> argparse.ArgumentParser:
    from encomp._version import __version__

    p = argparse.ArgumentParser(prog="encomp", description="Covert navigation for ground robots (EnCoMP).")
    p.add_argument("--version", action="version", version=f"encomp-nav {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _commands():
        importlib.import_module(f"encomp.cli.{name}").register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc = args.func(args)
    except EncompError as exc:
        print(f"encomp: error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"encomp: error: {exc}", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
