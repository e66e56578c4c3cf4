"""Gymnasium environments (top layer; needs the optional ``gym`` extra: ``pip install 'encomp-nav[gym]'``).

``encomp/CovertNav-v0`` — the simulator as a :class:`gymnasium.Env`
(:class:`encomp.envs.covert_nav.CovertNavEnv`)::

    import gymnasium
    env = gymnasium.make("encomp.envs:encomp/CovertNav-v0", scenario="forest")
    obs, info = env.reset(seed=0)

The ``module:id`` form makes gymnasium import :mod:`encomp.envs`, which registers the
id (``import encomp.envs`` does the same; ``import encomp`` never imports gymnasium).
The package also declares the ``gymnasium.envs`` entry point (``register_envs``) for
Gymnasium releases that load plugins at import; 1.0 does not.
"""
from __future__ import annotations

__all__ = ["ENV_ID", "register_envs", "CovertNavEnv", "CovertNavConfig"]

ENV_ID = "encomp/CovertNav-v0"
_ENTRY_POINT = "encomp.envs.covert_nav:CovertNavEnv"


def register_envs() -> None:
    """Register :data:`ENV_ID` with gymnasium (idempotent; the environment module loads on ``make``)."""
    from gymnasium.envs.registration import register, registry

    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point=_ENTRY_POINT)


def __getattr__(name: str):
    if name in ("CovertNavEnv", "CovertNavConfig"):
        from encomp.envs import covert_nav

        return getattr(covert_nav, name)
    raise AttributeError(f"module 'encomp.envs' has no attribute {name!r}")


try:
    import gymnasium  # noqa: F401
except ImportError as exc:  # the optional extra is missing: say which
    raise ImportError("encomp.envs needs gymnasium: pip install 'encomp-nav[gym]' (gymnasium==1.0.0)") from exc
register_envs()
