"""Candidate-path generation (OMPL), grid-optimal reference and baseline planners.

Layer 3: imports the ``encomp`` core and stages, never the pipeline.

Entry points:

* :func:`grid_optimal` — A*/Dijkstra reference on 8-connected cells.
* :mod:`planners.registry` — ``register`` / ``get`` / ``names`` of planners with
  one interface (``shortest``, ``cover-only``, ``phi-grid``, ``encomp``).
"""
from planners.grid_optimal import grid_optimal
from planners.types import Candidate, GridPath, PlannerResult, PlanStatus

__all__ = ["grid_optimal", "Candidate", "GridPath", "PlannerResult", "PlanStatus"]
