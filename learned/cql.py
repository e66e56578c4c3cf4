"""CQL loss pieces (Kumar et al. 2020), actor-free (layer 3).

For each twin ``j``::

    L_j = E_D[(Q_j(s, a) − y)²] + α · E_D[ log Σ_a exp Q_j(s, a) − Q_j(s, a_D) ]
    y   = r + γ (1 − done) · max_{a' ∈ A_grid} min_k Q̄_k(s', a')

``E_{a'∼π_θ} Q(s', a')`` is read with π_θ the greedy policy over the action grid
(the paper's deployment picks the best of a candidate set; there is no actor to
train). ``log Σ_a exp Q`` is exact over the grid in discrete mode; in continuous
mode it is the importance-sampled estimate ``log (1/N Σ_i exp Q(s, a_i) / μ(a_i))``
with ``a_i ∼ μ = U([-1, 1]²)`` (CQL(H) with uniform proposals).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch

__all__ = ["logsumexp_discrete", "logsumexp_sampled", "cql_regularizer", "td_target", "CQLTerms"]


def logsumexp_discrete(q_all: torch.Tensor) -> torch.Tensor:
    """``(B,)`` ``log Σ_a exp Q(s, a)`` over the ``K`` columns of ``q_all`` ``(B, K)``."""
    return torch.logsumexp(q_all, dim=1)


def logsumexp_sampled(q_samples: torch.Tensor, log_density: float | torch.Tensor) -> torch.Tensor:
    """``(B,)`` importance-sampled ``log ∫ exp Q(s, a) da`` from ``N`` samples ``(B, N)``
    drawn with density ``exp(log_density)``."""
    n = q_samples.shape[1]
    return torch.logsumexp(q_samples - log_density, dim=1) - math.log(n)


def cql_regularizer(lse: torch.Tensor, q_data: torch.Tensor) -> torch.Tensor:
    """``E_s[log Σ exp Q − Q(s, a_D)]`` (scalar)."""
    return (lse - q_data).mean()


def td_target(reward: torch.Tensor, done: torch.Tensor, q_next_min: torch.Tensor, gamma: float) -> torch.Tensor:
    """``r + γ (1 − done) max_a' min_k Q̄_k(s', a')``; ``q_next_min`` is ``(B, K)`` over grid actions."""
    return reward + gamma * (1.0 - done) * q_next_min.max(dim=1).values


@dataclass(frozen=True)
class CQLTerms:
    """Per-step scalars (floats) of the CQL objective, summed over twins where noted."""

    loss: float
    td: float          # mean squared TD error, average over twins
    reg: float         # CQL regularizer, average over twins
    q_data: float      # mean min-twin Q of dataset actions
    q_random: float    # mean min-twin Q of uniform random actions
