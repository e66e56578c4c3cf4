"""Ground segmentation on uneven terrain (stage layer).

Not a global plane: a local lowest-point surface, cut by a slope-cone test (Vosselman 2000)
and refined with the mean of the ground points per cell. See
:class:`~encomp.perception.config.GroundConfig`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from encomp.grid import SNAP_CELLS
from encomp.perception._kernels import (bilinear, candidate_mean, chamfer_fill, classify_points, classify_split,
                                         fill_where, first_surface, flat_cells, ground_bins, ground_bins_in,
                                         sample_prior, slope_rise)
from encomp.perception.config import GroundConfig

__all__ = ["GroundResult", "segment_ground", "GROUND_MARGIN_M", "GROUND_TOLERANCE_M", "DH0_M"]

#: an object cell rises more than this above the ground around it (the slope-cone test), m:
#: above the robot's 0.2 m step, below the lowest cover (0.5 m)
DH0_M = 0.3
#: terrain slope assumed between a cell and the ground around it when the cell-minimum surface
#: is refined (the rise accepted across a cell), deg
_MAX_SLOPE_DEG = 35.0
#: a cell whose points span more than this in z (a facade whose base is shadowed, a trunk,
#: foliage) never defines the surface; its ground is filled from the nearest flat cell, m
_MAX_CELL_SPREAD_M = 1.0
#: a point at most this above the surface is ground, m
GROUND_TOLERANCE_M = 0.2
#: a point up to this far below the surface is ground (pits, noise); farther below, the surface
#: estimate is wrong there (a facade seen over an obstacle) and the point is not ground, m
_MAX_BELOW_M = 1.0
#: points within this (plus the slope rise across a cell) of the lowest-point surface enter the
#: per-cell mean that refines it, m: smaller than the ground tolerance so the foot of a bush or a
#: trunk does not lift the surface (forest cover IoU 0.630 / 0.639 at 0.2 / 0.1 m)
_REFINE_TOLERANCE_M = 0.1
#: how far beyond a map's bounds points are kept for the ground estimate, m
GROUND_MARGIN_M = 5.0


@dataclass(frozen=True)
class GroundResult:
    """Ground segmentation of one cloud.

    Attributes:
        is_ground: ``(N,)`` bool, True for ground points.
        height_above_ground_m: ``(N,)`` z minus the ground surface under each point, m.
        surface: ``(nx, ny)`` ground height at the centres of ``cell_m`` cells
            starting at ``origin_xy_m`` (holes filled from the nearest ground cell);
            shape ``(0, 0)`` for an empty cloud.
        origin_xy_m: lower-left corner of the surface grid, m.
        cell_m: surface cell size, m.
    """

    is_ground: np.ndarray
    height_above_ground_m: np.ndarray
    surface: np.ndarray
    origin_xy_m: tuple[float, float]
    cell_m: float

    def height_at(self, xy_m: np.ndarray) -> np.ndarray:
        """Ground height (m) interpolated at world points ``(M, 2)``."""
        xy = np.ascontiguousarray(np.asarray(xy_m, dtype=np.float64).reshape(-1, 2))
        if self.surface.size == 0:
            return np.full(len(xy), np.nan)
        return bilinear(self.surface, self.origin_xy_m[0], self.origin_xy_m[1], self.cell_m,
                        np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1]))


def _fill_nearest(a: np.ndarray, valid: np.ndarray) -> np.ndarray:
    if valid.all():
        return a
    return chamfer_fill(a, valid)


def segment_ground(points: np.ndarray, config: GroundConfig = GroundConfig(), prior=None) -> GroundResult:
    """Split ``points`` ``(N, 3)`` (finite, world frame, m) into ground and non-ground.

    The cloud is binned on a ``config.cell_m`` grid of per-cell minima. A cell may define the
    surface when its points span at most 1 m in z and it passes the slope-cone test
    (:class:`Cone`, ``config.cone_slope_deg``); the other cells are filled from the nearest
    such cell, the surface is re-estimated as the mean of the points near it, and a point is
    ground when it lies from 1 m below to :data:`GROUND_TOLERANCE_M` above the (bilinear)
    surface.

    Args:
        prior: optional ``(GridSpec, g_sum, g_n)``: sums and counts of ground-point
            z per cell from earlier scans (a fused map's ``CellStats``): their means
            join the cone test as observed ground and fill cells this scan
            could not tell, so a canopy seen over shadowed ground is not taken
            for ground where the ground was seen before.
    An empty cloud gives empty arrays and an empty surface.
    """
    return _segment(points, config, prior, None, None)[0]


def segment_and_split(points: np.ndarray, config: GroundConfig, prior, bounds_xy, window: bool,
                      min_h: float, max_h: float):
    """:func:`segment_ground` of ``points`` whose x, y bounds are ``bounds_xy = (xmin, xmax, ymin,
    ymax)`` (as computed, not padded), and the split of its non-ground points: returns
    ``(GroundResult, p_ng (M, 3), hag_ng (M,), inb (K,), p_in (K, 3))`` with ``inb`` the
    indices among the non-ground points with ``min_h ≤ hag ≤ max_h`` (with ``window``,
    else empty) and ``p_in`` those points."""
    return _segment(points, config, prior, bounds_xy, (bool(window), float(min_h), float(max_h)))


def _segment(points, config, prior, bounds_xy, split):
    n = len(points)
    c = config.cell_m
    if n == 0:
        g = GroundResult(np.zeros(0, bool), np.zeros(0), np.zeros((0, 0)), (0.0, 0.0), c)
        return g, np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3))
    points = np.ascontiguousarray(points)
    if bounds_xy is None:
        x0, y0, nx, ny, zmin, zmax = ground_bins(points, float(c))
    else:
        x0, y0, nx, ny, zmin, zmax = ground_bins_in(points, float(c), *(float(b) for b in bounds_xy))
    if isinstance(c, int):
        x0, y0 = int(x0), int(y0)  # floor(min / c)·c of an int cell size is an int (the origin's type)
    # Cells with a tall column of points (a facade seen over an obstacle, a
    # trunk, foliage) do not define the surface; their ground comes from the fill.
    observed, flat = flat_cells(zmin, zmax, float(_MAX_CELL_SPREAD_M))
    keep = flat if flat.any() else observed.copy()
    tan_s = math.tan(math.radians(_MAX_SLOPE_DEG))
    # Slope-cone test (Vosselman 2000): a cell is not ground when some observed
    # cell is lower by more than dh0 + tan(cone_slope)·distance. It needs no ground
    # all around, so a canopy or facade amid shadowed cells is caught as long as
    # some ground was seen within reach of the cone.
    prior_z = None
    if prior is not None:
        pgrid, g_sum, g_n = prior
        prior_z = sample_prior(x0, y0, c, nx, ny, pgrid.x_min_m, pgrid.y_min_m, pgrid.resolution_m,
                               pgrid.nx, pgrid.ny, SNAP_CELLS, g_sum, g_n)
        if not np.isfinite(prior_z).any():
            prior_z = None
    cone = config.cone_slope_deg < 90.0
    base, seed = first_surface(zmin, observed, keep, prior_z if prior_z is not None else np.zeros((0, 0)),
                               prior_z is not None, cone,
                               math.tan(math.radians(config.cone_slope_deg)) * c if cone else 0.0,
                               float(DH0_M))
    surface1 = _fill_nearest(base, seed)

    # The cell minimum sits at the downhill edge: accept points up to the slope
    # rise across a cell, then re-estimate the surface as their per-cell mean.
    rise = slope_rise(surface1, float(c), float(tan_s))
    mean = candidate_mean(surface1, rise, x0, y0, c, points, keep, _REFINE_TOLERANCE_M)
    valid = np.isfinite(mean)
    if valid.any():
        surface = fill_where(mean, valid)
    else:
        surface = surface1
    # Points a little below the surface (pits, noise) are ground; far below, the
    # surface there is wrong (a facade whose base was shadowed): not ground.
    if split is None:
        hag, is_ground = classify_points(surface, x0, y0, c, points, GROUND_TOLERANCE_M, _MAX_BELOW_M)
        return (GroundResult(is_ground, hag, surface, (x0, y0), c),)
    hag, is_ground, p_ng, hag_ng, inb, p_in = classify_split(surface, x0, y0, c, points, GROUND_TOLERANCE_M,
                                                             _MAX_BELOW_M, *split)
    return GroundResult(is_ground, hag, surface, (x0, y0), c), p_ng, hag_ng, inb, p_in
