"""One scan through the perception stage: ground, clusters, cover, cell statistics."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from encomp.errors import InputError
from encomp.grid import GridSpec
from encomp.maps import MultiMap
from encomp.grid import SNAP_CELLS
from encomp.perception._kernels import (accumulate_scan, add_cell_weights, band_cover_xy, circle_fits,
                                        disc_cell_weights, finite_crop_bbox, grid2_labels, ground_in_cells,
                                        ground_under_cover, labelled_mask, point_cover_band, round_discs, seen_beneath,
                                        stamp_discs)
from encomp.perception.cloud import as_cloud_array
from encomp.perception.clusters import ClusterStats, Clusters, cluster_points, cluster_stats, cover_mask
from encomp.perception.config import PerceptionConfig
from encomp.perception.ground import GROUND_MARGIN_M, GroundResult, segment_and_split
from encomp.perception.layers import CellStats, build_layers

__all__ = ["ScanResult", "Columns", "find_columns", "RoundObjects", "find_round_objects", "process_scan", "scan_stats",
           "maps_from_points", "COVER_PUSH_M", "MIN_CELL_FRACTION"]

#: with the sensor position known, a cover point counts in the cover map this much further along
#: its ray (m): a LiDAR sees an object's near face, whose returns lie on the cell edge toward the
#: sensor
COVER_PUSH_M = 0.15
#: fewest linked facade columns that make cover, and the largest RMS distance (m) of their xy
#: centres from their best line (see ``CoverConfig.facade_link_m``)
_FACADE_MIN_COLUMNS = 3
_FACADE_LINE_RMS_M = 0.1
#: ground under cover: azimuth bin of one firing column, deg: the VLP-32C (the simulated sensor) fires every 0.2°
_UNDER_AZ_STEP_DEG = 0.2
#: a cover point nearer to the sensor than the ground return by less than this (a wall's foot) does
#: not put it under cover, m
_UNDER_MIN_GAP_M = 0.1
#: ground returns farther from the sensor are not tested, m: 90 % of the flagged returns inside a
#: footprint lie within 9.4 m while those outside reach 22 m; the cap keeps the test under 1 ms
_UNDER_MAX_RANGE_M = 30.0
#: a fitted disc counts in the cells it covers at least this share of (4×4 sub-samples per cell;
#: the most covered cell when none reaches it): a 5 % sliver of a cell is not the object's
MIN_CELL_FRACTION = 0.25
#: cover points of the band join one column candidate when their xy cells (this size, m) touch
_COLUMN_LINK_M = 0.25
#: a column's circle fit: RMS radial residual at most ``_COLUMN_RMS_M + _COLUMN_RMS_REL·R`` (m), at least
#: ``_COLUMN_MIN_POINTS`` points
_COLUMN_RMS_M = 0.03
_COLUMN_RMS_REL = 0.1
_COLUMN_MIN_POINTS = 8
#: round objects: azimuth bin of the silhouette, deg: two firings of the VLP-32C (0.2°), so each bin holds a return
#: (0.2° bins, one firing per bin, gave forest / mixed IoU 0.723 / 0.776 against 0.774 / 0.780)
_ROUND_AZ_DEG = 0.4
#: the run of bins is split at more than this many empty bins
_ROUND_GAP_BINS = 2
#: ... and at a range jump above this (a depth edge), m; a bin is *cut* when the cluster goes on
#: above the band no farther than this beyond the outline while the band's returns reach its top
_ROUND_JUMP_M = 0.3
#: hysteresis of the split at an interior range maximum (two objects side by side), m
_ROUND_KINK_M = 0.05
#: fewest bins of a fitted piece
_ROUND_MIN_POINTS = 13
#: radius range of a fitted disc, m (the largest is ``CoverConfig.round_max_radius_m``)
_ROUND_MIN_RADIUS_M = 0.3
#: RMS radial residual at most ``_ROUND_RMS_M + _ROUND_RMS_REL·R`` (m): a box corner seen diagonally fits a
#: circle with an RMS of ~0.1·R and is rejected
_ROUND_RMS_M = 0.03
_ROUND_RMS_REL = 0.02
#: the arc spans at least this about the centre, deg
_ROUND_MIN_ARC_DEG = 60.0
#: the arc bows out of its chord by at least this many RMS residuals (a wall face never does)
_ROUND_MIN_SAG_RMS = 3.0
#: a completed disc weighs this × (the piece's band points / disc cells) cover points per cell
_ROUND_WEIGHT = 1.0
#: at most this share of a piece's bins may be cut (the outline may be the band's cut through a canopy)
_ROUND_CUT_FRAC = 0.25
#: fewer than ``_ROUND_BENEATH_MAX`` returns lie within ``_ROUND_INNER_FRAC·R`` of the centre more than
#: ``_ROUND_BENEATH_M`` below the object's lowest return (ground seen beneath the middle: an overhang)
_ROUND_INNER_FRAC = 0.5
_ROUND_BENEATH_M = 0.6
_ROUND_BENEATH_MAX = 3


@dataclass(frozen=True)
class Columns:
    """Thin round cover objects (trunks, poles) of one scan, found by :func:`find_columns`.

    Attributes:
        center_xy_m: ``(K, 2)`` fitted circle centres, world frame, m.
        radius_m: ``(K,)`` fitted radii, m.
        n_points: ``(K,)`` band cover points of each column.
        point_mask: ``(N,)`` bool over the scan's points: the point belongs to a column
            (it is then left out of the per-point cover counts).
    """

    center_xy_m: np.ndarray
    radius_m: np.ndarray
    n_points: np.ndarray
    point_mask: np.ndarray

    @classmethod
    def none(cls, n: int) -> "Columns":
        return cls(np.zeros((0, 2)), np.zeros(0), np.zeros(0, np.int64), np.zeros(n, bool))


@dataclass(frozen=True)
class RoundObjects:
    """Round cover objects (bushes, shrubs) of one scan completed from their visible arc,
    found by :func:`find_round_objects`.

    Attributes:
        center_xy_m: ``(K, 2)`` fitted circle centres, world frame, m.
        radius_m: ``(K,)`` fitted radii, m.
        n_points: ``(K,)`` band cover points of the fitted piece of each object.
    """

    center_xy_m: np.ndarray
    radius_m: np.ndarray
    n_points: np.ndarray

    @classmethod
    def none(cls) -> "RoundObjects":
        return cls(np.zeros((0, 2)), np.zeros(0), np.zeros(0, np.int64))


@dataclass(frozen=True)
class ScanResult:
    """Everything perception derived from one cloud.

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
        return int(np.count_nonzero(self.cluster_stats.is_cover))


def process_scan(points, config: PerceptionConfig = PerceptionConfig(), bounds_xy_m=None,
                 ground_prior=None, origin_m=None) -> ScanResult:
    """Ground removal, Euclidean clustering and cover identification of one cloud.

    Args:
        points: ``(N, 3)`` x, y, z in m (world frame for mapping). NaN/inf rows are
            dropped and counted; an empty cloud gives an empty, valid result.
        bounds_xy_m: optional ``(x_min, y_min, x_max, y_max)``: points outside are
            dropped and counted in ``n_cropped`` before anything else.
        ground_prior: optional ``(GridSpec, g_sum, g_n)`` of earlier scans (see
            :func:`~encomp.perception.ground.segment_ground`).
        origin_m: optional sensor position ``(x, y, z)`` (m) for the ground seen under
            cover objects (``CoverConfig.overhang_reach_m``).
    Raises:
        InputError: ``points`` has the wrong shape or is not numeric, or (without
            bounds) spans more than ``config.ground.max_extent_m``.
    """
    p = as_cloud_array(points, "points")
    # non-finite rows dropped, then the crop (as clean_points and the xy and |z| crop), and the bounds: one pass
    crop = bounds_xy_m is not None
    x0, y0, x1, y1 = (float(b) for b in bounds_xy_m) if crop else (0.0, 0.0, 0.0, 0.0)
    keep, n_dropped, n_cropped, lo, hi = finite_crop_bbox(p, crop, x0, y0, x1, y1,
                                                          float(config.ground.max_extent_m))
    if n_dropped or n_cropped:
        p = p[keep]
    if len(p):
        span = hi - lo
        if float(span.max()) > config.ground.max_extent_m:
            raise InputError(f"points span {span.round(1).tolist()} m (x, y, z), more than "
                             f"GroundConfig.max_extent_m={config.ground.max_extent_m}; pass bounds_xy_m to crop")
    if origin_m is not None:
        o = np.asarray(origin_m, dtype=np.float64).ravel()
        if o.shape != (3,) or not np.all(np.isfinite(o)):
            raise InputError(f"origin_m must be three finite numbers (x, y, z), got {origin_m!r}")
    ccfg = config.cluster
    window = ccfg.min_height_m > 0 or math.isfinite(ccfg.max_height_m)
    # the ground, and the non-ground points split off in the same pass (the cloud's bounds from above)
    ground, p_ng, hag_ng, inb, p_in = segment_and_split(
        p, config.ground, ground_prior, (lo[0], hi[0], lo[1], hi[1]) if len(p) else None, window,
        ccfg.min_height_m, ccfg.max_height_m)
    if window:
        sub = cluster_points(p_in, ccfg)
        labels = np.full(len(p_ng), -1, np.int64)
        labels[inb] = sub.labels
        clusters = Clusters(labels, sub.n_clusters)
    else:
        clusters = cluster_points(p_ng, ccfg)
    cstats = cluster_stats(p_ng, hag_ng, clusters, config.cover)
    cv = config.cover
    if cv.facade_link_m > 0 and cstats.n_points.size:
        cstats = _link_facades(cstats, cv)
    is_cover, band_h, cover_label = point_cover_band(ground.is_ground, clusters.labels, cstats.is_cover,
                                        np.ascontiguousarray(cstats.bbox_min[:, 2]), cstats.base_height_m,
                                        ground.height_above_ground_m, p)
    if origin_m is not None and cv.overhang_reach_m > 0 and len(p):
        under = ground_under_cover(p, ground.is_ground, is_cover, band_h, float(cv.band_m), float(o[0]), float(o[1]),
                                   float(o[2]), math.radians(_UNDER_AZ_STEP_DEG), float(cv.overhang_reach_m),
                                   float(_UNDER_MIN_GAP_M), float(_UNDER_MAX_RANGE_M))
    else:
        under = np.zeros(len(p), bool)
    return ScanResult(p, int(n_dropped), int(n_cropped), ground, clusters, cstats, is_cover, band_h, under, cover_label)


@lru_cache(maxsize=8)
def _plain_height_rule(cv):
    # the config without CoverConfig.h_top_base_max_m (validating a new config per scan costs 0.1 ms)
    return replace(cv, h_top_base_max_m=0.0)


def _link_facades(cstats: ClusterStats, cv) -> ClusterStats:
    """Thin vertical columns of one face seen at a grazing angle, linked into cover
    (see ``CoverConfig.facade_link_m``)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    # the whole cover test but the volume (the plain height rule: columns stand on the ground)
    ok_but_v = cover_mask(cstats.n_points, cstats.height_m, np.full(cstats.n_points.shape, np.inf),
                          cstats.density_per_m3, cstats.base_height_m, _plain_height_rule(cv))
    cand = np.flatnonzero(ok_but_v & ~cstats.is_cover)
    if len(cand) < _FACADE_MIN_COLUMNS:
        return cstats
    c = 0.5 * (cstats.bbox_min[cand, :2] + cstats.bbox_max[cand, :2])
    near = ((c[:, None, :] - c[None, :, :]) ** 2).sum(-1) <= cv.facade_link_m ** 2
    _, roots = connected_components(csr_matrix(near), directed=False)
    cover = cstats.is_cover.copy()
    for r in np.unique(roots):
        g = np.flatnonzero(roots == r)
        if len(g) < _FACADE_MIN_COLUMNS:
            continue
        q = c[g] - c[g].mean(axis=0)
        # smallest principal axis: RMS distance of the column centres from their best line
        ev = np.linalg.eigvalsh(q.T @ q / len(g))
        if math.sqrt(max(float(ev[0]), 0.0)) <= _FACADE_LINE_RMS_M:
            cover[cand[g]] = True
    return replace(cstats, is_cover=cover)


def find_columns(result: ScanResult, origin_xy_m, config: PerceptionConfig = PerceptionConfig()) -> Columns:
    """Thin round cover objects of a scan taken from sensor position ``origin_xy_m``
    (see ``CoverConfig.column_max_radius_m``); none when that is 0."""
    cc = config.cover
    n = len(result.points)
    if cc.column_max_radius_m <= 0 or n == 0:
        return Columns.none(n)
    cand, x, y = band_cover_xy(result.is_cover, result.band_height_m, float(cc.band_m), result.points)
    if len(cand) < _COLUMN_MIN_POINTS:
        return Columns.none(n)
    lab, m = grid2_labels(x, y, float(_COLUMN_LINK_M))
    cx, cy, r, cnt, ok = circle_fits(x, y, lab, m, float(origin_xy_m[0]), float(origin_xy_m[1]),
                                     float(cc.column_max_radius_m), float(_COLUMN_RMS_M),
                                     float(_COLUMN_RMS_REL), int(_COLUMN_MIN_POINTS))
    mask = labelled_mask(n, cand, ok, lab)
    return Columns(np.column_stack([cx[ok], cy[ok]]), r[ok], cnt[ok].astype(np.int64), mask)


def find_round_objects(result: ScanResult, origin_xy_m, config: PerceptionConfig = PerceptionConfig(),
                       exclude=None) -> RoundObjects:
    """Round cover objects of a scan taken from sensor position ``origin_xy_m``, completed
    from the visible arc of their footprint's outline (see ``CoverConfig.round_max_radius_m``);
    none when that is 0. ``exclude``: ``(N,)`` bool, points left out (the columns' points)."""
    cc = config.cover
    n = len(result.points)
    if cc.round_max_radius_m <= 0 or n == 0:
        return RoundObjects.none()
    st = result.cluster_stats
    # every cover cluster: a bush beside a wall is one cluster with it, its arc a piece of the silhouette
    eligible = st.is_cover
    if not eligible.any():
        return RoundObjects.none()
    p = result.points
    lab = result.cover_label
    if lab is None:
        lab = np.full(n, -1, np.int32)
        lab[np.flatnonzero(~result.ground.is_ground)] = result.clusters.labels
        lab[~result.is_cover] = -1
    cx, cy, r, cnt, cl = round_discs(
        p, np.flatnonzero(result.is_cover), lab, result.band_height_m, float(cc.band_m), np.zeros(0, bool) if exclude is None else exclude, eligible,
        int(st.n_points[eligible].sum()), float(origin_xy_m[0]),
        float(origin_xy_m[1]), math.radians(_ROUND_AZ_DEG), int(_ROUND_GAP_BINS), float(_ROUND_JUMP_M),
        float(_ROUND_KINK_M), int(_ROUND_MIN_POINTS), float(_ROUND_MIN_RADIUS_M), float(cc.round_max_radius_m),
        float(_ROUND_RMS_M), float(_ROUND_RMS_REL), math.radians(_ROUND_MIN_ARC_DEG), float(_ROUND_MIN_SAG_RMS),
        float(_ROUND_CUT_FRAC))
    if len(r):
        # ground seen beneath the disc's middle: an overhang (a canopy seen over a wrong ground), not a solid
        under = seen_beneath(p, cx, cy, r, np.ascontiguousarray(st.bbox_min[cl, 2]), float(_ROUND_INNER_FRAC),
                             float(_ROUND_BENEATH_M))
        ok = under < _ROUND_BENEATH_MAX
        cx, cy, r, cnt = cx[ok], cy[ok], r[ok], cnt[ok]
    return RoundObjects(np.column_stack([cx, cy]), r, cnt)


def scan_stats(result: ScanResult, grid: GridSpec, config: PerceptionConfig = PerceptionConfig(),
               into: CellStats | None = None, origin_xy_m=None, origin_z_m=None) -> CellStats:
    """Bin a processed scan into per-cell statistics on ``grid`` (points outside are skipped).

    Args:
        into: add to this accumulator (same grid) and return it.
        origin_xy_m: sensor position; when given, cover points count in the cover
            map :data:`COVER_PUSH_M` further along their ray, and thin round
            objects enter as fitted discs (see :class:`CoverConfig`).
        origin_z_m: the sensor's height (world z, m) when known: returns above it
            were seen from below (``CellStats.zmax_up``, the ``top_unseen`` layer).
    """
    stats = CellStats.empty(grid) if into is None else into
    p = result.points
    if len(p) == 0:
        return stats
    push = float(COVER_PUSH_M) if origin_xy_m is not None else 0.0
    ox, oy = (float(origin_xy_m[0]), float(origin_xy_m[1])) if origin_xy_m is not None else (0.0, 0.0)
    cols = find_columns(result, (ox, oy), config) if origin_xy_m is not None else Columns.none(len(p))
    t = config.traversability
    # ground seen under a cover object counts as cover here (and still as ground)
    cover_pts = result.is_cover | result.under_cover if result.under_cover.any() else result.is_cover
    wcell = None
    if origin_xy_m is not None and config.cover.round_max_radius_m > 0:
        rounds = find_round_objects(result, (ox, oy), config, cols.point_mask)
        if len(rounds.radius_m):
            d = grid.resolution_m
            # the completed disc weighs like the object's points spread over it
            cells = np.maximum(1.0, np.pi * rounds.radius_m ** 2 / (d * d))
            w = np.maximum(1, np.round(_ROUND_WEIGHT * rounds.n_points / cells)).astype(np.int64)
            wcell = np.zeros(grid.shape, np.int64)
            disc_cell_weights(np.ascontiguousarray(rounds.center_xy_m[:, 0]),
                              np.ascontiguousarray(rounds.center_xy_m[:, 1]), rounds.radius_m, w,
                              grid.x_min_m, grid.y_min_m, d, grid.nx, grid.ny, SNAP_CELLS,
                              float(MIN_CELL_FRACTION), wcell)
            # ground returns inside the footprint lie under the object's overhang: cover points there
            gcell = np.zeros(grid.shape, np.int64)
            ground_in_cells(p, result.ground.is_ground, result.under_cover, result.band_height_m,
                            float(config.cover.band_m), wcell,
                            grid.x_min_m, grid.y_min_m, d, grid.nx, grid.ny, SNAP_CELLS, gcell)
    stats.n_outside += accumulate_scan(
        p, result.ground.height_above_ground_m, result.band_height_m, result.ground.is_ground, cover_pts,
        grid.x_min_m, grid.y_min_m, grid.resolution_m, grid.nx, grid.ny, SNAP_CELLS, ox, oy, push,
        float(config.cover.band_m), float(t.robot_height_m + t.clearance_m),
        stats.n_all, stats.n_band, stats.n_cover, stats.zmax, stats.g_sum, stats.g_n, stats.obst_max,
        cols.point_mask, stats.n_band_ground, stats.zmin_ng,
        float(origin_z_m) if origin_z_m is not None else np.nan, stats.zmax_up, stats.n_orig, stats.g_min,
        float(t.step_max_m), stats.zobs_min, stats.zcov_min)
    if len(cols.radius_m):
        d = grid.resolution_m
        # Spread a column's points over its disc's cells so it weighs like its points.
        cells = np.maximum(1.0, np.pi * cols.radius_m ** 2 / (d * d))
        w = np.maximum(1, np.round(cols.n_points / cells)).astype(np.int64)
        stamp_discs(np.ascontiguousarray(cols.center_xy_m[:, 0]), np.ascontiguousarray(cols.center_xy_m[:, 1]),
                    cols.radius_m, w, grid.x_min_m, grid.y_min_m, d, grid.nx, grid.ny, SNAP_CELLS,
                    float(MIN_CELL_FRACTION), stats.n_band, stats.n_cover)
    if wcell is not None:
        add_cell_weights(wcell, gcell, stats.n_band, stats.n_cover, stats.n_band_ground, stats.fill_w, stats.fill_g)
    return stats


def maps_from_points(points, grid: GridSpec, config: PerceptionConfig = PerceptionConfig(),
                     goal_xy_m=None) -> MultiMap:
    """One cloud to a :class:`MultiMap` on ``grid`` (see :func:`build_layers` for the layers)."""
    m = GROUND_MARGIN_M
    res = process_scan(points, config, (grid.x_min_m - m, grid.y_min_m - m, grid.x_max_m + m, grid.y_max_m + m))
    return build_layers(scan_stats(res, grid, config), config, goal_xy_m)
