"""encomp-nav: covert navigation for ground robots (EnCoMP and beyond).

Start here::

    import encomp
    plan = encomp.plan(...)          # one decision (see encomp.pipeline)
    nav = encomp.Navigator(...)      # closed loop

Layers (imports only go down): core types (``types``, ``grid``, ``maps``,
``geometry``, ``errors``) <- stages (``perception``, ``atave``, ``localization``,
``control``) <- ``planners``, ``learned`` <- the pipeline (``navigation``,
``navigator``, ``pipeline``) <- the simulator, evaluation, bench, CLI, plots and
the Gymnasium env (``encomp.envs``). ``plan`` and ``Navigator`` are resolved
lazily so importing the core never imports the layers above it.
"""
from __future__ import annotations

from encomp.errors import ConfigError, EncompError, GoalError, GridError, InputError, ScenarioError
from encomp.geometry import Pose2, Trajectory
from encomp.grid import GridSpec
from encomp.maps import MultiMap

from encomp._version import __version__

__all__ = [
    "__version__", "GridSpec", "MultiMap", "Pose2", "Trajectory",
    "EncompError", "ConfigError", "InputError", "GridError", "GoalError", "ScenarioError",
    "plan", "Navigator",
]

_LAZY = {"plan": ("encomp.pipeline", "plan"), "Navigator": ("encomp.navigator", "Navigator")}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        mod, attr = _LAZY[name]
        try:
            return getattr(importlib.import_module(mod), attr)
        except ModuleNotFoundError as exc:
            if exc.name == mod:
                raise AttributeError(f"encomp.{name} is not available yet in this build ({mod} missing)") from None
            raise
    raise AttributeError(f"module 'encomp' has no attribute {name!r}")
