"""Planner comparison on simulator scenarios (top layer: imports the simulator).

:func:`truth_maps` builds the planner's inputs from the scenario's ground truth
(a perfect-perception stand-in): ``height`` (true max surface height),
``traversable`` (0 where a solid object footprint reaches within half a cell
diagonal of the cell centre), ``cover`` (1 on cells that cover objects reach
the same way), ``shelter`` (cover spread over ``shelter_radius_m``) and,
unless ATAVE's φ is supplied, an **oracle φ**: the true sight region of the
known threats at ``t_s`` (robot-height targets, line of sight, range, field of
view), 1 where some threat sees the cell, 0 elsewhere. The oracle is the best
case for a threat model; the pipeline replaces it with ATAVE's φ.

:func:`compare_planners` runs registered planners on one scenario and
measures each chosen path on the ground truth: length, ∫φ ds, and the
exposed share of the route by the simulator's ray casting
(:func:`encomp.sim.route_exposure`, threats at ``t_s`` or moving with the robot).
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from encomp.geometry import Pose2, densify_polyline
from encomp.grid import GridSpec
from encomp.maps import MultiMap

__all__ = ["truth_maps", "atave_phi", "compare_planners", "comparison_json", "PlannerRun", "Comparison"]


def truth_maps(sim, resolution_m: float = 0.5, t_s: float = 0.0, shelter_radius_m: float = 3.0,
               with_phi: bool = True) -> MultiMap:
    """Ground-truth planner maps of a :class:`encomp.sim.Simulator`'s scenario (see module doc)."""
    from encomp.sim import COVER_KINDS

    from encomp.sim.footprints import objects_clearance

    b = sim.scenario.bounds_m
    grid = GridSpec.from_bounds(b[0], b[1], b[2], b[3], resolution_m)
    world = sim.world
    height = world.height_truth(grid, samples_per_cell=2)
    X, Y = grid.cell_centers()
    xy = np.column_stack([X.ravel(), Y.ravel()])
    # a cell is occupied when a solid footprint comes within half its diagonal of the
    # centre (it may intersect the cell): conservative, and never misses a thin wall
    reach = resolution_m / math.sqrt(2.0)
    objs = sim.scenario.objects
    cover_objs = tuple(o for o in objs if o.kind in COVER_KINDS)
    clear = np.full(len(xy), np.inf)
    clear_c = np.full(len(xy), np.inf)
    for k in range(0, len(xy), 4096):
        if objs:
            clear[k:k + 4096] = objects_clearance(objs, xy[k:k + 4096])[0]
        if cover_objs:
            clear_c[k:k + 4096] = objects_clearance(cover_objs, xy[k:k + 4096])[0]
    occupied = (clear < reach).reshape(grid.shape)
    cover = (clear_c < reach).reshape(grid.shape).astype(np.float64)
    d = ndimage.distance_transform_edt(cover <= 0.0) * resolution_m
    shelter = np.clip(1.0 - d / shelter_radius_m, 0.0, 1.0)
    layers = {"height": height, "traversable": (~occupied).astype(np.float64), "cover": cover, "shelter": shelter}
    if with_phi:
        sight = sim.sight_map(grid, t_s=t_s)
        layers["phi"] = (sight.any(axis=0) & ~occupied).astype(np.float64)
    return MultiMap(grid, layers)


def atave_phi(sim, maps: MultiMap, sigma_m: float = 2.0, t_s: float = 0.0) -> MultiMap:
    """``maps`` with ATAVE's φ (:func:`encomp.atave.assess`) from a prior on the scenario's
    threats: each threat's position at ``t_s`` known with ``sigma_m`` uncertainty.

    """
    from encomp.atave import KnownThreat, ThreatBelief, assess

    xy, _, _ = sim.threat_states(t_s)
    belief = ThreatBelief.from_prior(maps.grid, [KnownThreat((float(p[0]), float(p[1])), sigma_m=sigma_m)
                                                 for p in xy])
    base = MultiMap(maps.grid, {k: v for k, v in maps.layers.items() if k != "phi"})
    phi = np.asarray(assess(base, belief).as_multimap()["phi"], dtype=np.float64)
    return base.with_layers(phi=phi)


@dataclass(frozen=True)
class PlannerRun:
    """One planner on one scenario: status, chosen path, truth figures and timings."""

    planner: str
    status: str
    path_m: np.ndarray
    candidates: list
    scores: list
    length_m: float
    phi_cost: float
    exposure_pct: float      # ground truth: % of route samples in some threat's sight
    collision_free: bool     # true geometry at the robot radius (World.collides)
    total_ms: float
    timings_ms: dict


@dataclass(frozen=True)
class Comparison:
    scenario: str
    maps: MultiMap
    runs: dict
    encomp_best_over_phi_grid: float
    encomp_valid: int
    encomp_hausdorff_m: float


def compare_planners(scenario, planners=("shortest", "cover-only", "phi-grid", "encomp"), *,
                     resolution_m: float = 0.5, seed: int = 0, maps: MultiMap | None = None,
                     moving_threats: bool = False, config=None, repeats: int = 3, sim=None) -> Comparison:
    """Run ``planners`` from the scenario's start to its goal and measure them on the truth.

    ``repeats``: each planner plans this many times (same planner instance, so the
    ``encomp`` roadmap is warm after the first); timings are the median, the path
    is the last one's.
    """
    from encomp.sim import Simulator, load_scenario, route_exposure
    from planners import registry
    from planners.roadmap import polyline_hausdorff

    if sim is None:
        sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
        sim = Simulator(sc, seed=seed)
    sc = sim.scenario
    mm = maps if maps is not None else truth_maps(sim, resolution_m)
    start: Pose2 = sc.start
    goal = np.asarray(sc.goal_xy, dtype=np.float64)
    radius = sim.config.robot.radius_m
    speed = 1.0 if moving_threats else None
    runs = {}
    for name in planners:
        pl = registry.get(name, config) if config is not None else registry.get(name)
        res, tot = None, []
        for _ in range(max(1, repeats)):
            res = pl.plan(mm, start, goal)
            tot.append(res.timings_ms.get("total", math.nan))
        if res.ok:
            c = res.candidates[res.chosen]
            exp = route_exposure(sim, res.path_m, spacing_m=0.5, t_s=0.0, speed_mps=speed)
            dense = densify_polyline(res.path_m, 0.25)
            coll = bool(any(sim.world.collides(p, radius) for p in dense[1:]))
            runs[name] = PlannerRun(name, res.status.value, res.path_m, [x.points_m for x in res.candidates],
                                    res.scores.tolist(), c.length_m, c.phi_cost, 100.0 * float(exp.mean()),
                                    not coll, float(np.median(tot)), res.timings_ms)
        else:
            runs[name] = PlannerRun(name, res.status.value, res.path_m, [], [], math.nan, math.nan, math.nan,
                                    False, float(np.median(tot)), res.timings_ms)
    ratio, valid, haus = math.nan, 0, math.nan
    if "encomp" in runs and "phi-grid" in runs and runs["encomp"].candidates:
        enc = registry.get("encomp", config) if config is not None else registry.get("encomp")
        r = enc.plan(mm, start, goal)
        pg = registry.get("phi-grid", config) if config is not None else registry.get("phi-grid")
        g = pg.plan(mm, start, goal)
        if r.ok and g.ok:
            ratio = min(c.cost for c in r.candidates) / g.candidates[0].cost
            valid = sum(c.valid for c in r.candidates)
            hs = [polyline_hausdorff(a.points_m, b.points_m) for a, b in itertools.combinations(r.candidates, 2)]
            haus = float(np.median(hs)) if hs else 0.0
    return Comparison(sc.name, mm, runs, ratio, valid, haus)



def comparison_json(c: Comparison, maps_source: str = "truth (oracle phi)") -> dict:
    """JSON-ready summary of a :class:`Comparison` (paths as lists of [x, y] in m)."""
    def num(v):
        v = float(v)
        return None if not math.isfinite(v) else round(v, 4)

    out = {
        "scenario": c.scenario,
        "maps": maps_source,
        "grid": {"shape": list(c.maps.grid.shape), "resolution_m": c.maps.grid.resolution_m},
        "encomp_best_over_phi_grid": num(c.encomp_best_over_phi_grid),
        "encomp_valid_candidates": int(c.encomp_valid),
        "encomp_median_pairwise_hausdorff_m": num(c.encomp_hausdorff_m),
        "planners": {},
    }
    for name, r in c.runs.items():
        out["planners"][name] = {
            "status": r.status,
            "length_m": num(r.length_m),
            "phi_cost": num(r.phi_cost),
            "exposure_pct": num(r.exposure_pct),
            "collision_free": bool(r.collision_free),
            "total_ms_median": num(r.total_ms),
            "timings_ms": {k: num(v) for k, v in r.timings_ms.items()},
            "n_candidates": len(r.candidates),
            "scores": [num(v) for v in r.scores],
            "path_m": np.round(np.asarray(r.path_m), 3).tolist(),
            "candidates_m": [np.round(np.asarray(p), 3).tolist() for p in r.candidates],
        }
    return out
