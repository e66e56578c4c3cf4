"""Register ``encomp/CovertNav-v0`` with gymnasium without importing gymnasium.

:func:`install` (called by ``import encomp``): if gymnasium is already imported, the
environment is registered now; if it is installed but not imported, a one-shot
import hook registers it right after ``import gymnasium`` finishes; if it is absent,
nothing happens. So ``import encomp`` stays as fast as before and works without the
``gym`` extra, and ``gymnasium.make("encomp/CovertNav-v0")`` works after ``import encomp``.
"""
from __future__ import annotations

import importlib.abc
import importlib.util
import sys

__all__ = ["install"]


def _register() -> None:
    try:
        from encomp.envs import register_envs

        register_envs()
    except Exception:  # a broken optional peer must never break the gymnasium import itself
        pass


class _Loader(importlib.abc.Loader):
    def __init__(self, inner, finder):
        self.inner = inner
        self.finder = finder

    def create_module(self, spec):
        return self.inner.create_module(spec)

    def exec_module(self, module):
        self.inner.exec_module(module)
        if self.finder in sys.meta_path:  # one shot
            sys.meta_path.remove(self.finder)
        _register()

    def __getattr__(self, name):
        return getattr(self.inner, name)


class _AfterGymnasium(importlib.abc.MetaPathFinder):
    """Finds gymnasium with the other finders and wraps its loader; stays in place until
    gymnasium is actually imported (a bare ``find_spec`` probe does not use it up)."""

    _busy = False

    def find_spec(self, fullname, path, target=None):
        if fullname != "gymnasium" or self._busy:
            return None
        self._busy = True
        try:
            spec = importlib.util.find_spec(fullname)
        finally:
            self._busy = False
        if spec is not None and spec.loader is not None:
            spec.loader = _Loader(spec.loader, self)
        return spec


def install() -> None:
    if sys.modules.get("gymnasium") is not None:
        _register()
    elif not any(isinstance(f, _AfterGymnasium) for f in sys.meta_path):
        if importlib.util.find_spec("gymnasium") is not None:
            sys.meta_path.insert(0, _AfterGymnasium())
