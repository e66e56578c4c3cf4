"""``encomp maps FILE --out DIR``: a LAS/LAZ/PCD/PLY cloud to map layers (PNG + NPZ) and
per-point ground labels.

Writes to ``DIR`` (each file atomically):

* ``maps.npz``: the layers (``layer_<name>``, ``(nx, ny)``) and the grid
  (``grid_origin_m``, ``grid_resolution_m``, ``grid_shape``, ``grid_frame_id``);
* ``points.npz``: one row per point of the file, in the file's order: ``xyz`` ``(N, 3)``
  float64 m as read, ``finite`` (the row had three finite coordinates; other rows are not
  processed), ``ground`` and ``cover`` (bool: ground point; point of a cover object) and
  ``classification`` (uint8, ASPRS: 2 ground, 1 unclassified, 0 a non-finite row);
* ``points.las`` with ``--las``: the finite points with that ``classification`` and an
  extra ``cover`` byte (1 cover, 0 not), coordinates at 1 mm;
* ``summary.json``: counts, the grid, the perception overrides, the sparsity figures and
  the warnings;
* one PNG per layer unless ``--no-png``.

Sparse clouds: the ground filter (:class:`~encomp.perception.GroundConfig`) bins the
cloud into ``ground.cell_m`` squares and takes each square's lowest point as a ground
candidate, checked against the squares around it. When a square holds only one point,
that point is its own minimum and, with no neighbour nearby, it passes as ground (an
airborne cloud with points 17 m apart becomes all ground). The cloud is **too sparse**
when more than :data:`SPARSE_SINGLE_SHARE` of its occupied ``cell_m`` squares hold a
single point; the command then warns (stderr and ``summary.json``) and suggests a larger
``--set ground.cell_m``.
"""
from __future__ import annotations

import os
import sys

#: The cloud is too sparse for the ground filter when more than this share of the occupied
#: ``GroundConfig.cell_m`` squares hold exactly one point (see the module docstring).
SPARSE_SINGLE_SHARE = 0.5

#: ASPRS LAS classification codes written to ``points.npz`` / ``points.las``.
CLASS_NEVER, CLASS_UNCLASSIFIED, CLASS_GROUND = 0, 1, 2


def register(sub) -> None:
    p = sub.add_parser("maps", help="point cloud file (LAS/LAZ/PCD/PLY) to height/cover/shelter/"
                       "traversability/goal maps as PNG and NPZ, and per-point ground labels")
    p.add_argument("file", help="point cloud: .las, .laz, .pcd or .ply (x, y, z in m, z up)")
    p.add_argument("--out", required=True, help="output folder (created)")
    p.add_argument("--resolution", "--resolution-m", dest="resolution_m", type=float, default=0.5,
                   metavar="M", help="map cell size, m per cell (default 0.5)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="SUB.FIELD=VALUE",
                   help="perception config override, e.g. ground.cell_m=5 (repeatable; as eval --perception-set)")
    p.add_argument("--goal", type=float, nargs=2, metavar=("X", "Y"), default=None,
                   help="goal position (m) for the goal layers")
    p.add_argument("--las", action="store_true", help="also write points.las with a classification field")
    p.add_argument("--no-png", action="store_true", help="write no PNG")
    p.set_defaults(func=_run)


def _atomic_write(path: str, write) -> str:
    """Call ``write(tmp_path)`` on a temporary file beside ``path`` (same suffix), then rename it
    onto ``path`` (:func:`encomp._io.atomic_path`: normal file mode; the temporary file is
    removed when ``write`` raises)."""
    from encomp._io import atomic_path

    with atomic_path(path) as tmp:
        write(str(tmp))
    return path


def write_npz(mm, path: str) -> str:
    """Write a MultiMap's layers and grid to ``path`` (atomically)."""
    import numpy as np

    g = mm.grid

    def write(tmp):
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **{f"layer_{k}": np.asarray(v) for k, v in mm.layers.items()},
                                grid_origin_m=np.array([g.x_min_m, g.y_min_m]),
                                grid_resolution_m=np.array(g.resolution_m), grid_shape=np.array(g.shape),
                                grid_frame_id=np.array(g.frame_id))

    return _atomic_write(path, write)


def write_points_npz(path: str, xyz, finite, ground, cover, classification) -> str:
    """Write the per-point labels (see the module docstring) to ``path`` (atomically)."""
    import numpy as np

    def write(tmp):
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, xyz=xyz, finite=finite, ground=ground, cover=cover,
                                classification=classification)

    return _atomic_write(path, write)


def write_points_las(path: str, xyz, classification, cover) -> str:
    """Write finite points ``(M, 3)`` m with ASPRS ``classification`` and a ``cover`` extra byte
    to a LAS 1.2 file ``path`` (point format 3, 1 mm scale; atomically)."""
    import laspy
    import numpy as np

    hdr = laspy.LasHeader(point_format=3, version="1.2")
    hdr.scales = np.array([0.001, 0.001, 0.001])
    hdr.offsets = np.floor(xyz.min(axis=0)) if len(xyz) else np.zeros(3)
    hdr.add_extra_dim(laspy.ExtraBytesParams(name="cover", type=np.uint8, description="1: cover object"))
    las = laspy.LasData(hdr)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    las.classification = classification.astype(np.uint8)
    las.cover = cover.astype(np.uint8)
    return _atomic_write(path, lambda tmp: las.write(tmp))


def sparsity(xy, cell_m: float) -> dict:
    """How sparse ``xy`` ``(N, 2)`` (m) is for a ground filter of ``cell_m`` squares:
    ``occupied_cells``, ``single_point_share`` (share of the occupied squares holding one
    point), ``median_points_per_cell`` and ``sparse`` (``single_point_share`` above
    :data:`SPARSE_SINGLE_SHARE`)."""
    import numpy as np

    if len(xy) == 0:
        return {"cell_m": float(cell_m), "occupied_cells": 0, "single_point_share": 0.0,
                "median_points_per_cell": 0.0, "sparse": False}
    ij = np.floor((xy - xy.min(axis=0)) / cell_m).astype(np.int64)
    _, counts = np.unique(ij[:, 0] * (int(ij[:, 1].max()) + 1) + ij[:, 1], return_counts=True)
    share = float(np.count_nonzero(counts == 1) / len(counts))
    return {"cell_m": float(cell_m), "occupied_cells": int(len(counts)), "single_point_share": share,
            "median_points_per_cell": float(np.median(counts)), "sparse": share > SPARSE_SINGLE_SHARE}


def run_maps(file: str, out: str, resolution_m: float = 0.5, goal=None, png: bool = True, sets=(),
             las: bool = False) -> dict:
    """Library entry of the command: writes the files of the module docstring to ``out``.

    Args:
        resolution_m: map cell size, m.
        sets: ``SUB.FIELD=VALUE`` perception overrides (:func:`~encomp.perception.config_with`).
        las: also write ``points.las``.

    Returns:
        the summary (also written to ``summary.json``); ``warnings`` lists what the command
        warned about (a sparse cloud).

    Raises:
        InputError / ConfigError: a bad resolution, goal or override (before the file is
            read), an unreadable file, a cloud with no finite point, or a grid too large for
            the resolution (the message names the option or the file).
    """
    import json
    import math

    import numpy as np

    from encomp.errors import InputError
    from encomp.grid import MAX_CELLS, RESOLUTION_RANGE_M, GridSpec
    from encomp.perception import PerceptionConfig, build_layers, config_with, process_scan, read_point_cloud, scan_stats
    from encomp.perception.cloud import as_cloud_array

    lo_r, hi_r = RESOLUTION_RANGE_M
    if isinstance(resolution_m, bool) or not (isinstance(resolution_m, (int, float)) and math.isfinite(resolution_m)
                                               and lo_r <= resolution_m <= hi_r):
        raise InputError(f"--resolution must be a number of m per cell in [{lo_r:g}, {hi_r:g}], got {resolution_m!r}")
    if goal is not None:
        g = np.asarray(goal, dtype=np.float64).ravel()
        if g.shape != (2,) or not np.all(np.isfinite(g)):
            raise InputError(f"--goal must be two finite numbers X Y (m), got {goal!r}")
        goal = (float(g[0]), float(g[1]))
    sets = list(sets)
    cfg = config_with(PerceptionConfig(), sets)  # a bad key or value fails here, before the file is read
    xyz = as_cloud_array(read_point_cloud(file), f"file {file!r}")
    finite = np.isfinite(xyz).all(axis=1)
    if not finite.any():
        raise InputError(f"file {file!r}: no finite points to map")
    lo = xyz[finite, :2].min(axis=0)
    hi = xyz[finite, :2].max(axis=0)
    hi = np.maximum(hi, lo + resolution_m)
    # Snap the origin to whole cells so maps of overlapping files line up.
    lo = np.floor(lo / resolution_m) * resolution_m
    n_cells = math.ceil((hi[0] - lo[0]) / resolution_m + 1) * math.ceil((hi[1] - lo[1]) / resolution_m + 1)
    if n_cells > MAX_CELLS:
        raise InputError(f"--resolution {resolution_m!r} m gives about {n_cells:.3g} cells for the "
                         f"{hi[0] - lo[0]:.0f} x {hi[1] - lo[1]:.0f} m cloud in {file!r}, more than {MAX_CELLS}")
    grid = GridSpec.from_bounds(float(lo[0]), float(lo[1]), float(hi[0]) + 1e-6, float(hi[1]) + 1e-6, resolution_m)
    res = process_scan(xyz, cfg)
    pts = res.points
    mm = build_layers(scan_stats(res, grid, cfg), cfg, goal)

    n = len(xyz)
    ground = np.zeros(n, bool)
    cover = np.zeros(n, bool)
    ground[finite] = res.ground.is_ground
    cover[finite] = res.is_cover
    cls = np.where(finite, np.where(ground, CLASS_GROUND, CLASS_UNCLASSIFIED), CLASS_NEVER).astype(np.uint8)
    sp = sparsity(pts[:, :2], cfg.ground.cell_m)
    warnings = []
    if sp["sparse"]:
        warnings.append(
            f"cloud too sparse for the ground filter: {100 * sp['single_point_share']:.0f} % of the occupied "
            f"{cfg.ground.cell_m:g} m ground cells hold a single point (more than "
            f"{100 * SPARSE_SINGLE_SHARE:.0f} %), so lone points are taken for ground; "
            f"try --set ground.cell_m=<a few point spacings>")

    os.makedirs(out, exist_ok=True)
    npz = write_npz(mm, os.path.join(out, "maps.npz"))
    pnpz = write_points_npz(os.path.join(out, "points.npz"), xyz, finite, ground, cover, cls)
    las_path = write_points_las(os.path.join(out, "points.las"), pts, cls[finite], cover[finite]) if las else None
    pngs = []
    if png:
        from encomp.plots.maps import save_layers_png

        pngs = save_layers_png(mm, out)
    summary = {"file": os.fspath(file), "points": int(len(pts)), "rows": int(n), "dropped_nonfinite": res.n_dropped,
               "ground_points": int(np.count_nonzero(ground)), "cover_points": int(np.count_nonzero(cover)),
               "cover_objects": res.n_cover_objects, "resolution_m": float(resolution_m), "grid": list(grid.shape),
               "grid_origin_m": [grid.x_min_m, grid.y_min_m], "perception_sets": sets, "sparsity": sp,
               "warnings": warnings, "npz": npz, "points_npz": pnpz, "las": las_path, "png": pngs}
    path = os.path.join(out, "summary.json")

    def write(tmp):
        with open(tmp, "w") as fh:
            json.dump(summary, fh, indent=2)

    summary["summary"] = _atomic_write(path, write)
    return summary


def _run(args) -> int:
    s = run_maps(args.file, args.out, args.resolution_m, args.goal, not args.no_png, args.sets, args.las)
    for w in s["warnings"]:
        print(f"encomp: warning: {w}", file=sys.stderr)
    print(f"{s['points']} points ({s['dropped_nonfinite']} non-finite dropped, {s['ground_points']} ground), "
          f"grid {s['grid'][0]}x{s['grid'][1]} at {s['resolution_m']:g} m, {s['cover_objects']} cover objects")
    wrote = [s["npz"], s["points_npz"]] + ([s["las"]] if s["las"] else []) + [s["summary"]]
    print("wrote " + ", ".join(wrote) + (f" and {len(s['png'])} PNGs" if s["png"] else ""))
    return 0
