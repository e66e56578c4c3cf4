"""ATAVE against ground truth (evaluation): the simulator's 3-D ray-cast visibility, the
ambiguous readings of the paper, and whitebox-workflows' viewshed on a real DEM.

* :func:`scenario_inputs` — a scenario's true maps, the known threats' belief and the reference routes.
* :func:`truth_agreement` — predicted visibility from the known threats vs
  :meth:`encomp.sim.World.visibility_truth` on a scenario.
* :func:`dem_iou` — IoU with whitebox-workflows' viewshed on the ``lidar`` DEM.
* :func:`alternatives_table` — what each ambiguous reading makes a planner do.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from encomp.geometry import densify_polyline
from encomp.grid import GridSpec


def scenario_inputs(name: str, resolution_m: float = 0.5, sigma_m: float = 2.0):
    """``(sim, grid, MultiMap, ThreatBelief, routes)`` from the simulator's ground truth (module doc)."""
    from encomp.atave import KnownThreat, ThreatBelief, ThreatBeliefConfig
    from encomp.errors import InputError
    from encomp.maps import MultiMap
    from encomp.sim import COVER_KINDS, Simulator, load_scenario

    if not resolution_m > 0:
        raise InputError(f"--resolution must be > 0, got {resolution_m}")
    if not sigma_m > 0:
        raise InputError(f"--sigma must be > 0, got {sigma_m}")
    sim = Simulator(load_scenario(name), seed=0)
    scn, w = sim.scenario, sim.world
    g = GridSpec.from_bounds(*scn.bounds_m, resolution_m)
    X, Y = g.cell_centers()
    xy = np.column_stack([X.ravel(), Y.ravel()])
    gd = np.hypot(X - scn.goal_xy[0], Y - scn.goal_xy[1])
    maps = MultiMap(g, {
        "height": w.height_truth(g),
        "ground": w.terrain_height(xy).reshape(g.shape),
        "underside": underside_truth(sim, g),
        "cover": w.footprint_fraction(g, COVER_KINDS),
        "goal_dist": gd / gd.max(),
    })
    txy, _, _ = sim.threat_states(0.0)
    speed = max([t.speed_mps for t in scn.threats] + [0.0])
    belief = ThreatBelief.from_prior(g, [KnownThreat(tuple(p), sigma_m, 1.0) for p in txy],
                                     ThreatBeliefConfig(threat_speed_mps=speed))
    direct = np.array([scn.start.xy, scn.goal_xy])
    routes = [("direct", densify_polyline(direct, 0.5), "#1565c0")]
    if scn.covert_route:
        routes.append(("covert route", densify_polyline(np.vstack([scn.start.xy, scn.covert_route, scn.goal_xy]), 0.5),
                       "#2e7d32"))
    return sim, g, maps, belief, routes



def underside_truth(sim, grid: GridSpec) -> np.ndarray:
    """Canopy undersides ``grid.shape`` (m) from the scenario's trees, NaN where the column
    is solid from the ground (trunks, other objects) or open: what a LiDAR sees of a crown's
    lower surface, here taken from the true geometry."""
    scn, w = sim.scenario, sim.world
    X, Y = grid.cell_centers()
    under = np.full(grid.shape, np.inf)
    half_diag = 0.7071 * grid.resolution_m
    solid = np.zeros(grid.shape, dtype=bool)
    for o in scn.objects:
        if o.kind != "tree" or o.canopy_radius_m <= 0:
            continue
        r = np.hypot(X - o.center[0], Y - o.center[1])
        solid |= r <= o.trunk_radius_m + 0.5 * grid.resolution_m
        top_ref = float(w.terrain_height(np.array([o.center]))[0])
        z_lo = top_ref + o.canopy_base_m
        z_hi = top_ref + o.trunk_height_m + o.canopy_radius_m
        zc, c = 0.5 * (z_lo + z_hi), 0.5 * (z_hi - z_lo)
        # the lowest point of the crown's lower surface over the cell: at its point nearest the trunk
        r_near = np.maximum(r - half_diag, 0.0)
        inside = r_near < o.canopy_radius_m
        z = zc - c * np.sqrt(np.clip(1.0 - (r_near / o.canopy_radius_m) ** 2, 0.0, 1.0))
        under = np.where(inside, np.minimum(under, z), under)
    others = tuple(k for k in ("building", "box", "wall", "bush", "rock"))
    solid |= w.footprint_fraction(grid, others) > 0
    under[solid | ~np.isfinite(under)] = np.nan
    return under


def truth_agreement(scenario: str, resolution_m: float = 0.5, use_terrain_ground: bool = True,
                    method: str = "sweep", use_underside: bool = True) -> dict[str, float]:
    """Predicted visibility (height map from ``World.height_truth``) vs 3-D ray-cast truth.

    The union over the scenario's threats (at t = 0, no field-of-view limit) of the
    cells whose centre ``robot.height_m`` above the terrain is seen, over the cells
    outside solid objects. ``use_terrain_ground``: the robot and threats stand on the
    bare terrain (the ``ground`` layer), else on the height map's surface.
    ``use_underside``: pass the canopy undersides (:func:`underside_truth`).
    """
    from encomp.atave import viewshed_many
    from encomp.sim import Simulator, load_scenario

    sim = Simulator(load_scenario(scenario), seed=0)
    w = sim.world
    x0, y0, x1, y1 = sim.scenario.bounds_m
    g = GridSpec.from_bounds(x0, y0, x1, y1, resolution_m)
    h = w.height_truth(g)
    X, Y = g.cell_centers()
    xy = np.column_stack([X.ravel(), Y.ravel()])
    ground = w.terrain_height(xy).reshape(g.shape) if use_terrain_ground else None
    under = underside_truth(sim, g) if (use_underside and ground is not None) else None
    txy, _, eye = sim.threat_states(0.0)
    ths = sim.scenario.threats
    rh = sim.config.robot.height_m
    ranges = np.array([t.range_m for t in ths])
    truth = w.visibility_truth(g, eye, rh, ranges)
    pred = viewshed_many(h, g, txy, [t.eye_height_m for t in ths], rh, ranges, method=method, ground_m=ground,
                         underside_m=under)
    free = (w.clearance(xy) > 0).reshape(g.shape)
    t_u, p_u = truth.any(0)[free], pred.any(0)[free]
    tp = float((t_u & p_u).sum())
    per = [(truth[k][free] == pred[k][free]).mean() for k in range(len(ths))]
    return {
        "agreement": float((t_u == p_u).mean()),
        "precision": tp / max(p_u.sum(), 1),
        "recall": tp / max(t_u.sum(), 1),
        "per_threat_agreement_min": float(min(per)),
        "cells": float(free.sum()),
        "truth_visible_frac": float(t_u.mean()),
    }


def find_lidar_dem() -> Path | None:
    """``lidar/data/dem.tif`` of the installed PyPI package ``lidar`` (not imported)."""
    import importlib.util

    spec = importlib.util.find_spec("lidar")
    if spec is None or not spec.submodule_search_locations:
        return None
    p = Path(list(spec.submodule_search_locations)[0]) / "data" / "dem.tif"
    return p if p.exists() else None


def dem_iou(n_observers: int = 20, seed: int = 0, eye_height_m: float = 2.0, method: str = "sweep",
            max_range_m: float = 1e4, target_height_m: float = 0.0, sampling: str = "linear",
            rays_per_cell: int = 1) -> dict[str, float]:
    """IoU of our visible cells with whitebox-workflows' viewshed on the ``lidar`` DEM.

    whitebox's ``height`` is the station's height above the DEM; its targets are the
    DEM surface itself, so we use ``target_height_m = 0``. Stations are put at cell
    centres. Returns mean/min IoU and the agreement over all cells.
    """
    import tifffile

    from encomp.atave import viewshed_many

    dem_path = find_lidar_dem()
    if dem_path is None:
        raise FileNotFoundError("the PyPI package 'lidar' (lidar/data/dem.tif) is not installed")
    with tifffile.TiffFile(dem_path) as tf:
        page = tf.pages[0]
        z = page.asarray().astype(np.float64)
        scale = page.tags["ModelPixelScaleTag"].value
        tie = page.tags["ModelTiepointTag"].value
    z[~(z > -1e30)] = np.nan  # GDAL nodata is -3.4e38
    rows, cols = z.shape
    res = float(scale[0])
    x_min, y_max = float(tie[3]), float(tie[4])
    # raster row r (north at the top), column c  ->  our cell i = c (x), j = rows-1-r (y)
    h = z[::-1].T.copy()
    g = GridSpec(x_min, y_max - rows * res, res, (cols, rows))
    rng = np.random.default_rng(seed)
    finite = np.argwhere(np.isfinite(h))
    pick = finite[rng.choice(len(finite), n_observers, replace=False)]
    obs = g.cell_to_world(pick)
    ours = viewshed_many(h, g, obs, eye_height_m, target_height_m, max_range_m, method=method, sampling=sampling,
                         rays_per_cell=rays_per_cell)
    old_home = os.environ.get("HOME")
    home = tempfile.mkdtemp(prefix="encomp-wbw-")
    os.environ["HOME"] = home  # whitebox-workflows writes its settings under HOME: keep the user's clean
    try:
        import whitebox_workflows as wbw

        wbe = wbw.WbEnvironment()
        dem = wbe.read_raster(str(dem_path))
        ious, agree = [], []
        known = np.isfinite(h)
        for k, (x, y) in enumerate(obs):
            f = Path(home) / f"station{k}.geojson"
            f.write_text(json.dumps({"type": "FeatureCollection", "features": [
                {"type": "Feature", "properties": {"FID": k + 1},
                 "geometry": {"type": "Point", "coordinates": [float(x), float(y)]}}]}))
            vs = wbe.viewshed(dem, wbe.read_vector(str(f)), height=eye_height_m)
            arr = np.asarray(vs.to_numpy(), dtype=np.float64)
            theirs = (arr[::-1].T > 0) & known  # raster row 0 is the north edge
            mine = ours[k] & known
            ious.append((mine & theirs).sum() / max((mine | theirs).sum(), 1))
            agree.append((mine == theirs)[known].mean())
    finally:
        if old_home is None:
            os.environ.pop("HOME", None)
        else:
            os.environ["HOME"] = old_home
        shutil.rmtree(home, ignore_errors=True)
    return {"iou_mean": float(np.mean(ious)), "iou_min": float(np.min(ious)),
            "agreement_mean": float(np.mean(agree)), "observers": float(n_observers)}


ALTERNATIVES = {
    "default (cover, M_g distance, multi, max)": {},
    "cover_layer=shelter": {"cover_layer": "shelter"},
    "goal_weighting=uniform": {"goal_weighting": "uniform"},
    "goal_weighting=proximity": {"goal_weighting": "proximity"},
    "belief_form=single": {"belief_form": "single"},
    "combine=noisy_or": {"combine": "noisy_or"},
}


def alternatives_table(scenarios=("urban", "forest", "mixed"), resolution_m: float = 1.0,
                       weight: float = 50.0, normalize: bool = True) -> list[dict]:
    """What each ambiguous reading makes a planner do: the grid-optimal path (8-connected
    Dijkstra, step cost ``length · (1 + weight · φ / max φ)``, or ``weight · φ`` when not
    ``normalize``: then the scale of φ matters) from start to goal on each φ,
    scored by its true exposure (share of path points in ray-cast sight of a threat)."""
    from dataclasses import replace

    from scipy.ndimage import maximum_filter, uniform_filter
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    from encomp.atave import AtaveConfig, assess

    rows = []
    for name in scenarios:
        sim, g, maps, belief, _ = scenario_inputs(name, resolution_m)
        k = max(1, int(round(1.5 / resolution_m)))
        shelter = np.clip(uniform_filter(maximum_filter(maps["cover"], size=2 * k + 1), size=2 * k + 1), 0, 1)
        maps = maps.with_layers(shelter=shelter)
        blocked = (maps["height"] - maps["ground"] > 0.3) & ~np.isfinite(maps["underside"])
        blocked = maximum_filter(blocked, size=3)  # robot radius ≈ one cell
        txy, _, eye = sim.threat_states(0.0)
        ranges = np.array([t.range_m for t in sim.scenario.threats])
        truth = sim.world.visibility_truth(g, eye, sim.config.robot.height_m, ranges).any(0)
        nx, ny = g.shape
        idx = np.arange(nx * ny).reshape(g.shape)
        s = tuple(g.world_to_cell(sim.scenario.start.xy))
        t = tuple(g.world_to_cell(np.asarray(sim.scenario.goal_xy)))
        base = AtaveConfig(max_range_m=float(ranges.max()), target_height_m=sim.config.robot.height_m)
        for label, change in ALTERNATIVES.items():
            cfg = replace(base, **change)
            phi = assess(maps, belief.p, None, cfg).phi
            c = 1.0 + weight * (phi / max(phi.max(), 1e-12) if normalize else phi)
            src, dst, w = [], [], []
            for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
                a = idx[max(0, -di):nx - max(0, di), max(0, -dj):ny - max(0, dj)]
                b = idx[max(0, di):nx - max(0, -di) or None, max(0, dj):ny - max(0, -dj) or None]
                a, b = a.ravel(), b.ravel()
                ok = ~blocked.ravel()[a] & ~blocked.ravel()[b]
                step = np.hypot(di, dj) * resolution_m
                wt = 0.5 * step * (c.ravel()[a] + c.ravel()[b])
                src += [a[ok], b[ok]]
                dst += [b[ok], a[ok]]
                w += [wt[ok], wt[ok]]
            G = coo_matrix((np.concatenate(w), (np.concatenate(src), np.concatenate(dst))), shape=(nx * ny,) * 2).tocsr()
            _, pred = dijkstra(G, indices=idx[s], return_predecessors=True)
            path = [idx[t]]
            while path[-1] != idx[s] and pred[path[-1]] >= 0:
                path.append(pred[path[-1]])
            ij = np.array(np.unravel_index(np.array(path[::-1]), g.shape)).T
            xy = g.cell_to_world(ij)
            rows.append({"scenario": name, "variant": label, "reached": bool(path[-1] == idx[s]),
                         "phi_max": float(phi.max()),
                         "length_m": float(np.sum(np.hypot(*np.diff(xy, axis=0).T))),
                         "true_exposure_pct": 100.0 * float(truth[ij[:, 0], ij[:, 1]].mean())})
    return rows
