"""Candidate-path generation (OMPL), grid-optimal reference and baseline planners.

Layer 3: imports the ``encomp`` core and stages, never the pipeline.

Entry points:

* :func:`grid_optimal` — A*/Dijkstra reference on 8-connected cells.
* :mod:`planners.registry` — ``register`` / ``get`` / ``names`` (alias ``list``) of
  planners with one interface (``shortest``, ``cover-only``, ``phi-grid``,
  ``encomp``), the :class:`~planners.registry.Ranker` protocol the critic implements.
* :mod:`planners.candidates` — K diverse OMPL-roadmap candidates over φ.
* :mod:`planners.costs` — the objective ``∫ (length_weight + phi_weight·φ) ds``,
  exact per-cell integrals and collision checks, obstacle inflation.
* :mod:`planners.roadmap` — OMPL PRM growth and the numba graph kernels.
* :mod:`planners.synthetic` — reproducible synthetic φ worlds (tests, bench).
"""
from planners.grid_optimal import grid_optimal
from planners.types import Candidate, GridPath, PlannerResult, PlanStatus

__all__ = ["grid_optimal", "Candidate", "GridPath", "PlannerResult", "PlanStatus"]
