"""Offline dataset building, CQL training, and the critic that ranks candidates.

Layer 3: imports the ``encomp`` core and stages, never the pipeline.

* :mod:`learned.dataset` — goal relabelling, the paper's rewards (:mod:`learned.rewards`),
  augmentation, the HDF5 format.
* :mod:`learned.train` — CQL (twin Q + targets, conservative regularizer) with
  checkpoints and resume; :mod:`learned.checkpoint` — safetensors + JSON I/O.
* :mod:`learned.critic` — ``Critic.rank(state, candidates)``; :func:`load_default_critic`.
"""
from __future__ import annotations

from learned.observe import Action, action_from_path
from learned.spec import ActionSpace, CQLConfig, ObservationSpec

__all__ = ["Action", "action_from_path", "ActionSpace", "CQLConfig", "ObservationSpec",
           "Critic", "CriticState", "Ranking", "load_default_critic"]


def __getattr__(name: str):
    # torch is imported only when the critic is used
    if name in ("Critic", "CriticState", "Ranking", "load_default_critic"):
        from learned import critic

        return getattr(critic, name)
    raise AttributeError(f"module 'learned' has no attribute {name!r}")
