"""Up-front checks of the scenario names and files an entry point takes (top layer)."""
from __future__ import annotations

import os
from typing import Sequence

from encomp.errors import EncompError, InputError

__all__ = ["check_scenarios"]


def check_scenarios(arg: str, specs: str | os.PathLike | Sequence[str | os.PathLike]) -> list:
    """Load every scenario of ``specs`` (shipped names or files): a file that does not parse
    fails here too, not only an unknown name. Returns the :class:`~encomp.sim.Scenario` list.

    Raises:
        InputError: ``specs`` is empty, or a scenario cannot be loaded; the message names
            ``arg`` (e.g. ``--scenarios``) and carries the loader's message (file, field, value,
            the known names); the loader's :class:`~encomp.errors.ScenarioError` is its cause.
    """
    from encomp.sim import load_scenario

    specs = [specs] if isinstance(specs, (str, os.PathLike)) else list(specs)
    if not specs:
        raise InputError(f"{arg}: give at least one scenario name or file")
    out = []
    for s in specs:
        try:
            out.append(load_scenario(s))
        except EncompError as exc:
            raise InputError(f"{arg}: {exc}") from exc
    return out
