"""Perception against the simulator's ground truth (evaluation layer).

Drives a LiDAR along the scenario's reference route (``covert_route``, else the
straight start→goal line), fuses the scans into a world map covering the
scenario and compares with :class:`encomp.sim.World`'s truth:

* cover-footprint IoU: cells labelled cover (``cover ≥ shelter_cover_min``)
  against ``World.footprint_mask(grid)`` (cover kinds, trunks for trees, cells at
  least 25 % inside a footprint), over the cells the LiDAR saw (``cover`` not NaN:
  some point within the cover band);
* height error: median ``|h − h_true|`` over cells with a LiDAR point, ``h_true``
  from ``World.height_truth(grid)``;
  (``height_median_abs_err_open_sky_m``: the same over cells outside every tree
  canopy, where the truth is not a canopy top a ground LiDAR cannot see);
* false cover: cells labelled cover outside every true cover footprint (rocks
  and the ground under canopies count as open), as a share of the observed
  open cells.

Reported beside them:

* ``cover_iou_core`` / ``false_cover_rate_core``: the same with the *partial*
  cells left out (cells whose true footprint fraction is above 0 but below the
  25 % of the truth mask). Why: a 0.2 m trunk centred on a cell corner covers
  12.5 % of each of its four cells, so the truth mask holds no cell of it at
  all and any cell a LiDAR labels there counts as false cover on "open
  ground"; a cell 10 % covered by a trunk is not open ground either. Excluding
  the ambiguous cells from both sides is the usual don't-care band of
  segmentation scores. Both figures are reported; the targets are read on the
  original ones.
* ``height_median_abs_err_top_seen_m``: a ground LiDAR (0.6 m high, beams up to
  +15°) cannot see the top of a canopy, so the raw height error in a forest
  measures the canopy, not the sensor. This variant takes the median over the
  observed cells whose true top was *observable*: the highest of the cell's 4×4
  truth samples, raised 2 cm, is in line of sight (``World.line_of_sight``) of
  at least one scan's sensor position within the beam elevations
  (−25°..+15°) and the 100 m range. Defined from geometry only, independently of
  which returns the LiDAR produced.
* traversability against the true solid footprints (all objects; canopies are
  not solid) and the true slope: ``trav_blocked_free_rate`` is the share of
  known cells that are truly free (centre at least robot radius + one cell
  from every solid, slope under the limit less 5°) but labelled blocked;
  ``trav_free_in_solid_rate`` the share of known cells whose centre lies inside a
  solid footprint but labelled traversable; ``trav_blocked_free_under_canopy``
  counts the falsely blocked cells under a tree canopy.

And:

* ``height_median_abs_err_top_marked_m``: the height error over the observed cells
  that perception itself marks as having a seen top (``top_unseen`` layer 0: the
  cell's highest return was not above its scan's sensor, i.e. not hit from below).
  Unlike ``..._top_seen_m`` it needs no truth to select the cells: a consumer of the
  map knows which heights are only lower bounds (canopies, bush tops, facades
  above the sensor). ``n_top_marked_cells`` counts them.

Run ``encomp perception-eval [--out DIR]`` for all three scenarios.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from encomp.geometry import Pose2
from encomp.maps import MultiMap
from encomp.perception import FusedMap, PerceptionConfig

__all__ = ["PerceptionScore", "route_poses", "route_scans", "evaluate_perception", "trav_truth_masks", "trav_scores",
           ]


@dataclass(frozen=True)
class PerceptionScore:
    """Figures of one scenario (see the module docstring for the definitions)."""

    scenario: str
    n_scans: int
    n_points_mean: float
    cover_iou: float
    height_median_abs_err_m: float
    height_median_abs_err_open_sky_m: float
    false_cover_rate: float
    n_observed_cells: int
    n_true_cover_cells_observed: int
    n_labelled_cover_cells: int
    scan_ms_median: float
    cover_iou_core: float = float("nan")
    false_cover_rate_core: float = float("nan")
    height_median_abs_err_top_seen_m: float = float("nan")
    n_top_seen_cells: int = 0
    trav_blocked_free_rate: float = float("nan")
    trav_free_in_solid_rate: float = float("nan")
    trav_blocked_free_under_canopy: int = 0
    height_median_abs_err_top_marked_m: float = float("nan")
    n_top_marked_cells: int = 0


def route_poses(scenario, n_scans: int) -> list[Pose2]:
    """``n_scans`` poses evenly spaced by arc length along the reference route, heading along it."""
    pts = [tuple(scenario.start.xy)] + [tuple(p) for p in scenario.covert_route] + [tuple(scenario.goal_xy)]
    xy = np.array(pts, dtype=float)
    seg = np.hypot(*np.diff(xy, axis=0).T)
    keep = np.concatenate([[True], seg > 1e-9])
    xy = xy[keep]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    out = []
    for t in np.linspace(0.0, s[-1], n_scans):
        k = min(int(np.searchsorted(s, t, side="right")) - 1, len(xy) - 2)
        f = (t - s[k]) / max(s[k + 1] - s[k], 1e-9)
        p = xy[k] + f * (xy[k + 1] - xy[k])
        d = xy[k + 1] - xy[k]
        out.append(Pose2(float(p[0]), float(p[1]), math.atan2(d[1], d[0])))
    return out


def route_scans(scenario, n_scans: int, seed: int):
    """The evaluation's drive: ``n_scans`` LiDAR scans along :func:`route_poses` drawn with
    ``default_rng(seed)``. Returns ``(world, lidar, size_m, center_xy_m, [(pose, scan), ...])``,
    the map a square of ``size_m`` around ``center_xy_m`` covering the scenario's bounds."""
    from encomp.sim import Lidar, World

    world = World(scenario)
    lidar = Lidar()
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = scenario.bounds_m
    scans = [(pose, lidar.scan(world, pose, rng)) for pose in route_poses(scenario, n_scans)]
    return world, lidar, max(x1 - x0, y1 - y0), (0.5 * (x0 + x1), 0.5 * (y0 + y1)), scans


def evaluate_perception(name: str, n_scans: int = 8, resolution_m: float = 0.5, seed: int = 0,
                        config: PerceptionConfig = PerceptionConfig(),
                        ground_prior: bool = True) -> tuple[PerceptionScore, MultiMap, dict]:
    """Score perception on scenario ``name``; returns the score, the fused map and truth layers."""
    from encomp.sim import load_scenario

    sc = load_scenario(name)
    world, lidar, size, center, scans = route_scans(sc, n_scans, seed)
    fused = FusedMap(size_m=size, resolution_m=resolution_m, config=config, recenter_m=1e9,
                     center_xy_m=center, ground_prior=ground_prior)
    times, npts, eyes = [], [], []
    for pose, scan in scans:
        eyes.append(np.asarray(scan.origin_world, dtype=np.float64))
        pts = np.asarray(scan.points_world, dtype=np.float64)
        npts.append(len(pts))
        t0 = time.perf_counter()
        fused.update(pts, pose)
        times.append((time.perf_counter() - t0) * 1e3)
    mm = fused.to_multimap(goal_xy_m=sc.goal_xy)
    grid = mm.grid
    truth_fp = world.footprint_mask(grid)
    h_true = world.height_truth(grid)
    cover = mm["cover"]
    seen = np.isfinite(cover)
    lab = np.nan_to_num(cover, nan=0.0) >= config.shelter_cover_min
    inter = np.count_nonzero(lab & truth_fp & seen)
    union = np.count_nonzero((lab | truth_fp) & seen)
    open_seen = seen & ~truth_fp
    h = mm["height"]
    hs = np.isfinite(h) & np.isfinite(h_true)
    canopy = world.footprint_mask(grid, kinds=("tree",), include_canopy=True, min_fraction=1e-9)
    hs_open = hs & ~canopy
    frac = world.footprint_fraction(grid)
    care = ~((frac > 0) & (frac < 0.25))
    sc_ = seen & care
    inter_c = np.count_nonzero(lab & truth_fp & sc_)
    union_c = np.count_nonzero((lab | truth_fp) & sc_)
    open_c = sc_ & ~truth_fp
    top_seen = _top_seen(world, grid, hs, np.array(eyes), lidar)
    top_marked = hs & (mm["top_unseen"] == 0)
    tr = _trav_figures(world, grid, mm["traversable"], canopy, config)
    score = PerceptionScore(
        scenario=sc.name, n_scans=n_scans, n_points_mean=float(np.mean(npts)),
        cover_iou=inter / union if union else float("nan"),
        height_median_abs_err_m=float(np.median(np.abs(h[hs] - h_true[hs]))) if hs.any() else float("nan"),
        height_median_abs_err_open_sky_m=(float(np.median(np.abs(h[hs_open] - h_true[hs_open])))
                                          if hs_open.any() else float("nan")),
        false_cover_rate=float(np.count_nonzero(lab & open_seen) / max(np.count_nonzero(open_seen), 1)),
        n_observed_cells=int(np.count_nonzero(seen)),
        n_true_cover_cells_observed=int(np.count_nonzero(truth_fp & seen)),
        n_labelled_cover_cells=int(np.count_nonzero(lab & seen)),
        scan_ms_median=float(np.median(times)),
        cover_iou_core=inter_c / union_c if union_c else float("nan"),
        false_cover_rate_core=float(np.count_nonzero(lab & open_c) / max(np.count_nonzero(open_c), 1)),
        height_median_abs_err_top_seen_m=(float(np.median(np.abs(h[top_seen] - h_true[top_seen])))
                                          if top_seen.any() else float("nan")),
        n_top_seen_cells=int(np.count_nonzero(top_seen)),
        height_median_abs_err_top_marked_m=(float(np.median(np.abs(h[top_marked] - h_true[top_marked])))
                                            if top_marked.any() else float("nan")),
        n_top_marked_cells=int(np.count_nonzero(top_marked)),
        **tr,
    )
    return score, mm, {"footprint": truth_fp, "height_truth": h_true}


def _top_seen(world, grid, observed: np.ndarray, eyes: np.ndarray, lidar) -> np.ndarray:
    """Observed cells whose true top (highest 4×4 sample, +2 cm) one of ``eyes`` sees
    within the LiDAR's elevation span and range (see the module docstring)."""
    ii, jj = np.nonzero(observed)
    out = np.zeros(grid.shape, bool)
    if len(ii) == 0 or len(eyes) == 0:
        return out
    d = grid.resolution_m
    off = (np.arange(4) + 0.5) / 4 * d
    x0 = grid.x_min_m + ii * d
    y0 = grid.y_min_m + jj * d
    px = (x0[:, None, None] + off[None, :, None] + 0 * off[None, None, :]).reshape(len(ii), 16)
    py = (y0[:, None, None] + 0 * off[None, :, None] + off[None, None, :]).reshape(len(ii), 16)
    z = world.surface_height(np.column_stack([px.ravel(), py.ravel()])).reshape(len(ii), 16)
    k = np.nanargmax(np.where(np.isfinite(z), z, -np.inf), axis=1)
    r = np.arange(len(ii))
    tgt = np.column_stack([px[r, k], py[r, k], z[r, k] + 0.02])
    cfg = lidar.config
    el_lo, el_hi = math.radians(min(cfg.elevations_deg)), math.radians(max(cfg.elevations_deg))
    seen = np.zeros(len(ii), bool)
    for e in eyes:
        dxy = np.hypot(tgt[:, 0] - e[0], tgt[:, 1] - e[1])
        dz = tgt[:, 2] - e[2]
        el = np.arctan2(dz, dxy)
        cand = ~seen & (el >= el_lo) & (el <= el_hi) & (np.hypot(dxy, dz) <= cfg.max_range_m) & np.isfinite(dz)
        if cand.any():
            los = world.line_of_sight(e[None], tgt[cand])[0]
            seen[np.flatnonzero(cand)[los]] = True
    out[ii[seen], jj[seen]] = True
    return out


def trav_truth_masks(world, grid, config: PerceptionConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(free, solid)`` truth of the traversability figures on ``grid``: cell centres at
    least robot radius + one cell from every solid with the true slope under the limit
    less 5°, and centres inside a solid footprint."""
    X, Y = grid.cell_centers()
    xy = np.stack([X, Y], axis=-1)
    clear = world.clearance(xy.reshape(-1, 2)).reshape(grid.shape)
    h = world.terrain_height(xy)
    gx, gy = np.gradient(h, grid.resolution_m)
    slope_deg = np.degrees(np.arctan(np.hypot(gx, gy)))
    t = config.traversability
    return (clear >= t.robot_radius_m + grid.resolution_m) & (slope_deg < t.max_slope_deg - 5.0), clear < 0


def trav_scores(trav: np.ndarray, free_truth: np.ndarray, solid_truth: np.ndarray, canopy: np.ndarray) -> dict:
    """The traversability figures of the layer ``trav`` (NaN unknown) against the truth masks."""
    known = np.isfinite(trav)
    free = known & free_truth
    solid = known & solid_truth
    bf = free & (trav == 0)
    return {
        "trav_blocked_free_rate": float(np.count_nonzero(bf) / max(np.count_nonzero(free), 1)),
        "trav_free_in_solid_rate": float(np.count_nonzero(solid & (trav == 1)) / max(np.count_nonzero(solid), 1)),
        "trav_blocked_free_under_canopy": int(np.count_nonzero(bf & canopy)),
    }


def _trav_figures(world, grid, trav: np.ndarray, canopy: np.ndarray, config: PerceptionConfig) -> dict:
    return trav_scores(trav, *trav_truth_masks(world, grid, config), canopy)

