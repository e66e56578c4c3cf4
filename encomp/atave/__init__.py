"""ATAVE: threat belief, line-of-sight visibility, τ, ρ and φ (stage layer).

Imports only the core (:mod:`encomp.grid`, :mod:`encomp.maps`, ...); takes
arrays / :class:`~encomp.maps.MultiMap` layers as input, never the simulator.
"""
from encomp.atave.viewshed import line_of_sight, viewshed, viewshed_many

__all__ = ["viewshed", "viewshed_many", "line_of_sight"]
