"""Where the cover-footprint IoU is lost (diagnostics beside :mod:`encomp.evaluation.perception`).

The figures of :func:`encomp.evaluation.perception.evaluate_perception` are not
changed here; this module re-runs the same fusion from *cached* scans (the
LiDAR scans of the reference route, drawn with the same generator as the
evaluation, so the fused map is bit-identical) and splits the IoU's error:

* per true object kind (``building``, ``box``, ``wall``, ``trunk``, ``bush``):
  the truth cells (``World.footprint_mask``, 25 % rule) assigned to the kind
  covering most of the cell;
* missed truth cells: *unseen* (cover NaN: not in the IoU at all),
  *empty band* (seen, but no band point is cover: ``n_cover == 0``) and
  *diluted* (some cover points, density below ``shelter_cover_min``);
* extra labelled cells: *partial* (true fraction in (0, 25 %)), near a cover
  object (within one cell of a truth cell), *far* (elsewhere: open ground,
  rocks, the ground under canopies).

Run ``encomp perception-diag --cache DIR [--scenarios forest,mixed]``;
the first run draws the scans and the truth layers into ``DIR/<name>.npz`` (minutes),
later runs read them (seconds per configuration).
"""
from __future__ import annotations

import os
import time

import numpy as np

from encomp._io import atomic_path
from encomp.evaluation.perception import trav_scores
from encomp.maps import MultiMap
from encomp.perception import FusedMap, PerceptionConfig

__all__ = ["cached_drive", "fuse_cached", "iou_breakdown", "score_cached", "trav_truth", "KIND_NAMES"]

#: Kind codes of :func:`cached_drive`'s ``kind`` layer (0 none).
KIND_NAMES = ("none", "building", "box", "wall", "trunk", "bush")


def _scenario(name: str):
    """A scenario by name; ``gen-KIND-SEED`` is ``encomp.sim.generate(KIND, SEED)``."""
    from encomp.sim import generate, load_scenario

    if name.startswith("gen-"):
        _, kind, seed = name.split("-")
        return generate(kind, int(seed))
    return load_scenario(name)


def cached_drive(name: str, cache_dir: str, n_scans: int = 8, resolution_m: float = 0.5, seed: int = 0) -> dict:
    """Scans and truth of scenario ``name`` along the evaluation's route, cached in ``cache_dir``.

    Returns a dict: ``points`` (list of ``(N_k, 3)`` float64 world-frame scans), ``poses``
    (``(K, 3)`` x, y, yaw), ``origins`` (``(K, 3)`` sensor positions), ``footprint``,
    ``fraction`` (true cover-footprint fraction), ``kind`` (int8, :data:`KIND_NAMES` code of the
    kind covering most of each cell), ``frac_kind`` (``(5, nx, ny)`` per kind), ``height_truth``,
    ``grid`` (x_min, y_min, resolution, nx, ny, as floats), ``goal_xy``, ``center`` and ``size``.
    """
    path = os.path.join(cache_dir, f"{name}_{n_scans}_{resolution_m:g}_{seed}.npz")
    if os.path.exists(path):
        z = np.load(path, allow_pickle=False)
        k = int(z["n_scans"])
        return {"points": [z[f"p{i}"] for i in range(k)], "poses": z["poses"], "origins": z["origins"],
                **{n: z[n] for n in ("footprint", "fraction", "kind", "frac_kind", "height_truth", "grid",
                                     "goal_xy", "center", "size")}}
    from encomp.evaluation.perception import route_scans

    sc = _scenario(name)
    world, _, size, center, scans = route_scans(sc, n_scans, seed)
    pts, poses, origins = [], [], []
    for pose, scan in scans:
        pts.append(np.asarray(scan.points_world, dtype=np.float64))
        origins.append(np.asarray(scan.origin_world, dtype=np.float64))
        poses.append((pose.x_m, pose.y_m, pose.yaw_rad))
    grid = FusedMap(size_m=size, resolution_m=resolution_m, recenter_m=1e9, center_xy_m=center).grid
    kinds = (("building",), ("box",), ("wall",), ("tree",), ("bush",))
    frac_kind = np.stack([world.footprint_fraction(grid, kinds=k) for k in kinds])
    fraction = world.footprint_fraction(grid)
    kind = np.where(fraction > 0, 1 + np.argmax(frac_kind, axis=0), 0).astype(np.int8)
    out = {"points": pts, "poses": np.array(poses), "origins": np.array(origins),
           "footprint": fraction >= 0.25, "fraction": fraction, "kind": kind, "frac_kind": frac_kind,
           "height_truth": world.height_truth(grid),
           "grid": np.array([grid.x_min_m, grid.y_min_m, grid.resolution_m, grid.nx, grid.ny], float),
           "goal_xy": np.asarray(sc.goal_xy, float), "center": np.asarray(center, float), "size": np.float64(size)}
    os.makedirs(cache_dir, exist_ok=True)
    with atomic_path(path) as tmp:
        np.savez_compressed(tmp, n_scans=np.int64(n_scans), **{f"p{i}": p for i, p in enumerate(pts)},
                            **{k: v for k, v in out.items() if k != "points"})
    return out


def trav_truth(name: str, cache_dir: str, drive: dict, config: PerceptionConfig = PerceptionConfig()) -> dict:
    """Truth masks of the traversability figures (``free``, ``solid``, ``canopy``), cached beside
    the drive (see ``_trav_figures`` in :mod:`encomp.evaluation.perception`)."""
    path = os.path.join(cache_dir, f"{name}_trav.npz")
    if os.path.exists(path):
        z = np.load(path, allow_pickle=False)
        return {k: z[k] for k in ("free", "solid", "canopy")}
    from encomp.evaluation.perception import trav_truth_masks
    from encomp.grid import GridSpec
    from encomp.sim import World

    g = drive["grid"]
    grid = GridSpec(float(g[0]), float(g[1]), float(g[2]), (int(g[3]), int(g[4])))
    world = World(_scenario(name))
    free, solid = trav_truth_masks(world, grid, config)
    out = {"free": free, "solid": solid,
           "canopy": world.footprint_mask(grid, kinds=("tree",), include_canopy=True, min_fraction=1e-9)}
    with atomic_path(path) as tmp:
        np.savez_compressed(tmp, **out)
    return out


def fuse_cached(drive: dict, config: PerceptionConfig = PerceptionConfig(), ground_prior: bool = True):
    """Fuse the cached scans as :func:`~encomp.evaluation.perception.evaluate_perception` does.
    Returns ``(MultiMap, FusedMap, per-scan ms list)``."""
    from encomp.geometry import Pose2

    g = drive["grid"]
    fused = FusedMap(size_m=float(drive["size"]), resolution_m=float(g[2]), config=config, recenter_m=1e9,
                     center_xy_m=tuple(drive["center"]), ground_prior=ground_prior)
    times = []
    for p, (x, y, yaw) in zip(drive["points"], drive["poses"]):
        t0 = time.perf_counter()
        fused.update(p, Pose2(float(x), float(y), float(yaw)))
        times.append((time.perf_counter() - t0) * 1e3)
    return fused.to_multimap(goal_xy_m=drive["goal_xy"]), fused, times


def iou_breakdown(mm: MultiMap, drive: dict, config: PerceptionConfig = PerceptionConfig(),
                  stats=None) -> dict:
    """The IoU, false cover and their error split (see the module docstring)."""
    truth = drive["footprint"]
    frac = drive["fraction"]
    kind = drive["kind"]
    cover = mm["cover"]
    seen = np.isfinite(cover)
    lab = np.nan_to_num(cover, nan=0.0) >= config.shelter_cover_min
    inter = np.count_nonzero(lab & truth & seen)
    union = np.count_nonzero((lab | truth) & seen)
    open_seen = seen & ~truth
    out = {"iou": inter / union if union else float("nan"),
           "false_cover_rate": float(np.count_nonzero(lab & open_seen) / max(np.count_nonzero(open_seen), 1)),
           "n_hit": int(inter), "n_union": int(union)}
    miss = truth & ~lab
    n_cov = None if stats is None else stats.n_cover
    per = {}
    for code, kname in enumerate(KIND_NAMES):
        if code == 0:
            continue
        k = truth & (kind == code)
        if not k.any():
            continue
        d = {"truth": int(k.sum()), "truth_seen": int((k & seen).sum()), "hit": int((k & lab & seen).sum()),
             "miss_unseen": int((k & ~seen).sum())}
        ms = k & miss & seen
        if n_cov is not None:
            d["miss_empty"] = int((ms & (n_cov == 0)).sum())
            d["miss_diluted"] = int((ms & (n_cov > 0)).sum())
        else:
            d["miss_seen"] = int(ms.sum())
        per[kname] = d
    out["per_kind"] = per
    extra = lab & seen & ~truth
    from scipy.ndimage import binary_dilation

    near = binary_dilation(truth, np.ones((3, 3), bool))
    partial = (frac > 0) & (frac < 0.25)
    ex = {"partial": int((extra & partial).sum()), "near": int((extra & ~partial & near).sum()),
          "far": int((extra & ~partial & ~near).sum())}
    # the kind of the partial cells
    for code, kname in enumerate(KIND_NAMES):
        if code:
            c = int((extra & partial & (kind == code)).sum())
            if c:
                ex[f"partial_{kname}"] = c
    out["extra"] = ex
    out["miss_seen_total"] = int((miss & seen).sum())
    out["extra_total"] = int(extra.sum())
    return out


def score_cached(name: str, cache_dir: str, config: PerceptionConfig = PerceptionConfig()) -> dict:
    """Fuse the cached drive of ``name`` with ``config`` and return :func:`iou_breakdown` plus timing."""
    drive = cached_drive(name, cache_dir)
    mm, fused, times = fuse_cached(drive, config)
    out = iou_breakdown(mm, drive, config, fused.stats)
    out["scenario"] = name
    out["scan_ms_median"] = float(np.median(times))
    h = mm["height"]
    ht = drive["height_truth"]
    hs = np.isfinite(h) & np.isfinite(ht)
    out["height_median_abs_err_m"] = float(np.median(np.abs(h[hs] - ht[hs]))) if hs.any() else float("nan")
    tm = hs & (mm["top_unseen"] == 0)
    out["height_median_abs_err_top_marked_m"] = (float(np.median(np.abs(h[tm] - ht[tm]))) if tm.any()
                                                 else float("nan"))
    tt = trav_truth(name, cache_dir, drive, config)
    out.update(trav_scores(mm["traversable"], tt["free"], tt["solid"], tt["canopy"]))
    return out
