"""One scan through the perception stage (stage layer): crop, ground, clusters, cover, and the
scan's per-cell statistics (:class:`~encomp.perception.layers.CellStats`)."""
from __future__ import annotations

import math

import numpy as np

from encomp._validate import as_float_array
from encomp.errors import InputError
from encomp.grid import GridSpec
from encomp.maps import MultiMap
from encomp.perception.cloud import as_cloud_array, finite_crop_bbox
from encomp.perception.clusters import ClusterCover, Clusters, cluster_points, cluster_stats, link_facades, \
    point_cover_band
from encomp.perception.columns import MIN_CELL_FRACTION, Columns, Discs, find_columns, stamp_discs
from encomp.perception.config import PerceptionConfig
from encomp.perception.ground import GROUND_MARGIN_M, segment_and_split
from encomp.perception.layers import CellStats, ScanRule, accumulate_scan, build_layers
from encomp.perception.numeric import ScanPoints, cell_grid
from encomp.perception.overhang import find_ground_under_cover
from encomp.perception.round_objects import add_cell_weights, find_round_objects, round_cell_weights
from encomp.perception.scan import ScanResult

__all__ = ["ScanResult", "process_scan", "scan_stats", "maps_from_points", "COVER_PUSH_M"]

#: with the sensor position known, a cover point counts in the cover map this much further along
#: its ray (m): a LiDAR sees an object's near face, whose returns lie on the cell edge toward the
#: sensor
COVER_PUSH_M = 0.15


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
        origin_m: optional sensor position ``(x, y, z)`` (world, m) for the ground seen under
            cover objects (``CoverConfig.overhang_reach_m``).
    Raises:
        InputError: ``points`` has the wrong shape or is not numeric, ``origin_m`` is not three
            finite numbers, or (without bounds) the cloud spans more than
            ``config.ground.max_extent_m``.
    """
    p = as_cloud_array(points, "points")
    # non-finite rows dropped, then the crop (as clean_points and the xy and |z| crop), and the bounds: one pass
    crop = bounds_xy_m is not None
    if crop:
        b = as_float_array("bounds_xy_m", bounds_xy_m).ravel()
        if b.shape != (4,) or np.isnan(b).any():
            raise InputError(f"bounds_xy_m must be (x_min, y_min, x_max, y_max), m, got {bounds_xy_m!r}")
    x0, y0, x1, y1 = (float(v) for v in b) if crop else (0.0, 0.0, 0.0, 0.0)
    keep, n_dropped, n_cropped, lo, hi = finite_crop_bbox(p, crop, (x0, y0, x1, y1, float(config.ground.max_extent_m)))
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
    cv = config.cover
    cstats = cluster_stats(p_ng, hag_ng, clusters, cv)
    if cv.facade_link_m > 0 and cstats.n_points.size:
        cstats = link_facades(cstats, cv)
    is_cover, band_h, cover_label = point_cover_band(
        ground.is_ground, clusters.labels,
        tuple(ClusterCover(cstats.is_cover, np.ascontiguousarray(cstats.bbox_min[:, 2]), cstats.base_height_m)),
        ground.height_above_ground_m, p)
    if origin_m is not None:
        under = find_ground_under_cover(ScanPoints(p, ground.height_above_ground_m, band_h, ground.is_ground, is_cover),
                                        o, cv)
    else:
        under = np.zeros(len(p), bool)
    return ScanResult(p, int(n_dropped), int(n_cropped), ground, clusters, cstats, is_cover, band_h, under, cover_label)


def scan_stats(result: ScanResult, grid: GridSpec, config: PerceptionConfig = PerceptionConfig(),
               into: CellStats | None = None, origin_xy_m=None, origin_z_m=None) -> CellStats:
    """Bin a processed scan into per-cell statistics on ``grid`` (points outside are skipped).

    Args:
        into: add to this accumulator (same grid) and return it.
        origin_xy_m: sensor position (world, m); when given, cover points count in the cover
            map :data:`COVER_PUSH_M` further along their ray, thin round objects enter as fitted
            discs and round objects as completed discs (see
            :class:`~encomp.perception.config.CoverConfig`).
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
    weights = None
    if origin_xy_m is not None and config.cover.round_max_radius_m > 0:
        rounds = find_round_objects(result, (ox, oy), config, cols.point_mask)
        weights = round_cell_weights(result, rounds, grid, config)
    cg = tuple(cell_grid(grid))
    cells = tuple(stats.kernel_arrays())
    rule = ScanRule(ox, oy, float(origin_z_m) if origin_z_m is not None else np.nan, push, float(config.cover.band_m),
                    float(t.robot_height_m + t.clearance_m), float(t.step_max_m))
    stats.n_outside += accumulate_scan(
        tuple(ScanPoints(p, result.ground.height_above_ground_m, result.band_height_m, result.ground.is_ground,
                         cover_pts)), cols.point_mask, cg, tuple(rule), cells)
    if len(cols.radius_m):
        d = grid.resolution_m
        # Spread a column's points over its disc's cells so it weighs like its points.
        n_cells = np.maximum(1.0, np.pi * cols.radius_m ** 2 / (d * d))
        w = np.maximum(1, np.round(cols.n_points / n_cells)).astype(np.int64)
        stamp_discs(tuple(Discs(np.ascontiguousarray(cols.center_xy_m[:, 0]),
                                np.ascontiguousarray(cols.center_xy_m[:, 1]), cols.radius_m, w)),
                    cg, float(MIN_CELL_FRACTION), stats.n_band, stats.n_cover)
    if weights is not None:
        add_cell_weights(weights[0], weights[1], cells)
    return stats


def maps_from_points(points, grid: GridSpec, config: PerceptionConfig = PerceptionConfig(),
                     goal_xy_m=None) -> MultiMap:
    """One cloud (``(N, 3)``, world frame, m) to a :class:`MultiMap` on ``grid`` (see
    :func:`~encomp.perception.layers.build_layers` for the layers); points more than
    :data:`~encomp.perception.ground.GROUND_MARGIN_M` beyond the grid are dropped.

    Raises:
        InputError: ``grid`` is not a GridSpec, or a bad cloud."""
    if not isinstance(grid, GridSpec):
        raise InputError(f"grid must be a GridSpec, got {type(grid).__name__}")
    m = GROUND_MARGIN_M
    res = process_scan(points, config, (grid.x_min_m - m, grid.y_min_m - m, grid.x_max_m + m, grid.y_max_m + m))
    return build_layers(scan_stats(res, grid, config), config, goal_xy_m)
