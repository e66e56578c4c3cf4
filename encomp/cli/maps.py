"""``encomp maps FILE --out DIR``: a LAS/LAZ/PCD/PLY cloud to map layers (PNG + NPZ)."""
from __future__ import annotations

import os


def register(sub) -> None:
    p = sub.add_parser("maps", help="point cloud file (LAS/LAZ/PCD/PLY) to height/cover/shelter/"
                       "traversability/goal maps as PNG and NPZ")
    p.add_argument("file", help="point cloud: .las, .laz, .pcd or .ply (x, y, z in m, z up)")
    p.add_argument("--out", required=True, help="output folder (created)")
    p.add_argument("--resolution-m", type=float, default=0.5, help="cell size, m (default 0.5)")
    p.add_argument("--goal", type=float, nargs=2, metavar=("X", "Y"), default=None,
                   help="goal position (m) for the goal layers")
    p.add_argument("--no-png", action="store_true", help="write only the NPZ")
    p.set_defaults(func=_run)


def write_npz(mm, path: str) -> str:
    """Write a MultiMap's layers and grid to ``path`` (atomically)."""
    import numpy as np

    from encomp._io import atomic_path

    g = mm.grid
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **{f"layer_{k}": np.asarray(v) for k, v in mm.layers.items()},
                            grid_origin_m=np.array([g.x_min_m, g.y_min_m]),
                            grid_resolution_m=np.array(g.resolution_m), grid_shape=np.array(g.shape),
                            grid_frame_id=np.array(g.frame_id))
    return path


def run_maps(file: str, out: str, resolution_m: float = 0.5, goal=None, png: bool = True) -> dict:
    """Library entry of the command; returns a summary dict."""
    import math

    import numpy as np

    from encomp.errors import InputError
    from encomp.grid import GridSpec
    from encomp.perception import PerceptionConfig, build_layers, process_scan, read_point_cloud, scan_stats

    if not (isinstance(resolution_m, (int, float)) and math.isfinite(resolution_m) and resolution_m > 0):
        raise InputError(f"--resolution-m must be a positive number, got {resolution_m!r}")
    pts = read_point_cloud(file)
    cfg = PerceptionConfig()
    res = process_scan(pts, cfg)
    if len(res.points) == 0:
        raise InputError(f"file {file!r}: no finite points to map")
    lo = res.points[:, :2].min(axis=0)
    hi = res.points[:, :2].max(axis=0)
    hi = np.maximum(hi, lo + resolution_m)
    # Snap the origin to whole cells so maps of overlapping files line up.
    lo = np.floor(lo / resolution_m) * resolution_m
    grid = GridSpec.from_bounds(float(lo[0]), float(lo[1]), float(hi[0]) + 1e-6, float(hi[1]) + 1e-6, resolution_m)
    mm = build_layers(scan_stats(res, grid, cfg), cfg, goal)
    os.makedirs(out, exist_ok=True)
    npz = write_npz(mm, os.path.join(out, "maps.npz"))
    pngs = []
    if png:
        from encomp.plots.maps import save_layers_png

        pngs = save_layers_png(mm, out)
    return {"points": int(len(res.points)), "dropped_nonfinite": res.n_dropped, "grid": grid.shape,
            "cover_objects": res.n_cover_objects, "npz": npz, "png": pngs}


def _run(args) -> int:
    s = run_maps(args.file, args.out, args.resolution_m, args.goal, not args.no_png)
    print(f"{s['points']} points ({s['dropped_nonfinite']} non-finite dropped), grid {s['grid'][0]}x{s['grid'][1]}, "
          f"{s['cover_objects']} cover objects")
    print(f"wrote {s['npz']}" + (f" and {len(s['png'])} PNGs" if s["png"] else ""))
    return 0
