"""What perception derives from one cloud (stage layer): :class:`ScanResult`."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from encomp.perception.clusters import Clusters, ClusterStats
from encomp.perception.ground import GroundResult

__all__ = ["ScanResult"]


@dataclass(frozen=True)
class ScanResult:
    """Everything perception derived from one cloud (:func:`~encomp.perception.process_scan`).

    Attributes:
        points: ``(N, 3)`` the finite input points (world frame), m.
        n_dropped: input rows dropped for NaN/inf coordinates.
        n_cropped: finite rows dropped for lying outside ``bounds_xy_m``.
        ground: ground segmentation of ``points``.
        clusters: clusters of the non-ground points (labels index ``points[~ground.is_ground]``).
        cluster_stats: per-cluster ``h_j, v_j, d_j`` and the cover decision.
        is_cover: ``(N,)`` bool, point belongs to a cover object.
        band_height_m: ``(N,)`` height tested against ``CoverConfig.band_m``: above
            the local ground for non-cover points; for cover points above their
            object's lowest point (plus that point's height above ground when
            positive), so a wrong ground estimate under a canopy seen from afar
            does not pull the canopy into the band.
        under_cover: ``(N,)`` bool, ground point seen under a cover object's
            overhang (the bulge of a bush; see ``CoverConfig.overhang_reach_m``):
            it stays ground, and counts as a cover point in the cover map.
            All False when the sensor position was not given.
        cover_label: ``(N,)`` int32, the cluster of each cover point, ``-1`` for the
            other points (None when the result was built without it).
    """

    points: np.ndarray
    n_dropped: int
    n_cropped: int
    ground: GroundResult
    clusters: Clusters
    cluster_stats: ClusterStats
    is_cover: np.ndarray
    band_height_m: np.ndarray
    under_cover: np.ndarray
    cover_label: np.ndarray | None = None

    @property
    def n_cover_objects(self) -> int:
        """Clusters that passed the cover test."""
        return int(np.count_nonzero(self.cluster_stats.is_cover))
