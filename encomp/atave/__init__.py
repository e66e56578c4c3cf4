"""ATAVE: threat belief, line-of-sight visibility, τ, ρ and φ (stage layer; paper Algorithm 1).

Imports only the core (:mod:`encomp.grid`, :mod:`encomp.maps`, ...); takes
arrays / :class:`~encomp.maps.MultiMap` layers as input, never the simulator.

* :func:`viewshed`, :func:`viewshed_many`, :func:`line_of_sight` — visibility over a height map.
* :class:`ThreatBelief` — ``p_t(c)``: prior, Bayes update, motion (:mod:`encomp.atave.belief`).
* :func:`threat_tau`, :func:`rho`, :func:`phi`, :func:`assess` — τ, ρ, φ (:mod:`encomp.atave.assess`).
"""
from encomp.atave.assess import (
    AtaveConfig, AtaveResult, ThreatAssessment, VantagePoints, assess, assess_moving, goal_weight, phi, rho, threat_tau,
    vantage_weights,
)
from encomp.atave.belief import KnownThreat, ThreatBelief, ThreatBeliefConfig, ThreatObservation
from encomp.atave.viewshed import line_of_sight, viewshed, viewshed_many

__all__ = [
    "viewshed", "viewshed_many", "line_of_sight",
    "ThreatBelief", "ThreatBeliefConfig", "KnownThreat", "ThreatObservation",
    "AtaveConfig", "AtaveResult", "ThreatAssessment", "VantagePoints",
    "assess", "assess_moving", "threat_tau", "rho", "phi", "goal_weight", "vantage_weights",
]
