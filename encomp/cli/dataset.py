"""``encomp dataset collect|build|synth``: exploration logs and the offline CQL dataset (top layer)."""
from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dataset", help="collect exploration logs / build the offline CQL dataset")
    dsub = p.add_subparsers(dest="dataset_command", metavar="SUBCOMMAND")
    dsub.required = True

    c = dsub.add_parser("collect", help="goal-free exploration drives in procedurally generated worlds",
                        description="Drive a teleoperator-like behaviour policy in worlds from "
                                    "encomp.sim.generate (never the evaluation scenarios), recording LiDAR, "
                                    "odometry, GPS and threats; one HDF5 file per world. Resumable: existing "
                                    "world files are skipped.")
    c.add_argument("--worlds", type=int, required=True, help="number of worlds")
    c.add_argument("--out", required=True, help="output directory")
    c.add_argument("--seed", type=int, default=0, help="base seed (world k uses seed + k)")
    c.add_argument("--duration-s", type=float, default=240.0, help="drive length per world, s")
    c.add_argument("--kinds", default="urban,forest,mixed", help="comma-separated world kinds (cycled)")
    c.add_argument("--size-m", type=float, default=100.0, help="world edge, m")
    c.add_argument("--workers", type=int, default=2, help="parallel processes")
    c.add_argument("--no-progress", action="store_true")
    c.set_defaults(func=_collect)

    b = dsub.add_parser("build", help="process raw logs into the HDF5 dataset (perception + ATAVE maps)")
    b.add_argument("raw", help="directory of raw logs from `encomp dataset collect`")
    b.add_argument("--out", required=True, help="output HDF5 file")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--segments-per-log", type=int, default=40)
    b.add_argument("--augment-fraction", type=float, default=0.5)
    b.add_argument("--workers", type=int, default=1, help="parallel processes (one log each)")
    b.add_argument("--no-progress", action="store_true")
    b.set_defaults(func=_build)

    s = dsub.add_parser("synth", help="a dataset from synthetic map worlds (no simulator; for tests/smoke)")
    s.add_argument("--worlds", type=int, default=10)
    s.add_argument("--steps", type=int, default=200, help="decision steps per drive")
    s.add_argument("--out", required=True)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--segments-per-log", type=int, default=40)
    s.add_argument("--no-progress", action="store_true")
    s.set_defaults(func=_synth)


def _bar(total: int, off: bool, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="log", disable=off, dynamic_ncols=True)


def _synth(args: argparse.Namespace) -> int:
    import numpy as np

    from learned.dataset import BuildConfig, build_dataset, write_dataset
    from learned.synthetic import synthetic_logs

    cfg = BuildConfig(segments_per_log=args.segments_per_log)
    with _bar(args.worlds, args.no_progress, "synth") as bar:
        ds = build_dataset(synthetic_logs(args.worlds, args.seed, n_steps=args.steps), cfg,
                           np.random.default_rng(args.seed), progress=bar.update)
    write_dataset(ds, args.out, source=f"synthetic worlds={args.worlds} steps={args.steps} seed={args.seed}")
    print(f"wrote {args.out}: {len(ds)} transitions, {len(ds.maps)} frames")
    return 0


def _collect(args: argparse.Namespace) -> int:
    from encomp.evaluation.collect import CollectConfig, collect

    cfg = CollectConfig(duration_s=args.duration_s, size_m=args.size_m,
                        kinds=tuple(k.strip() for k in args.kinds.split(",") if k.strip()))
    res = collect(args.out, args.worlds, seed=args.seed, cfg=cfg, workers=args.workers,
                  progress=not args.no_progress)
    print(f"{res.written} world logs written, {res.skipped} already present, in {args.out}")
    return 0


def _build_one(job):
    import numpy as np

    from encomp.evaluation.collect import raw_log_sources
    from learned.dataset import build_dataset

    raw, k, cfg, seed = job
    src = raw_log_sources(raw)[k]
    return build_dataset([src()], cfg, np.random.default_rng([seed, k]))


def _build(args: argparse.Namespace) -> int:
    from encomp.evaluation.collect import raw_log_sources
    from learned.dataset import BuildConfig, merge_datasets, write_dataset

    from pathlib import Path

    from encomp.errors import InputError

    if args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    if Path(args.out).is_dir():  # found now, not when the built dataset is written
        raise InputError(f"--out {args.out!r} is a folder; give the HDF5 file to write")
    cfg = BuildConfig(segments_per_log=args.segments_per_log, augment_fraction=args.augment_fraction)
    sources = raw_log_sources(args.raw)
    jobs = [(args.raw, k, cfg, args.seed) for k in range(len(sources))]
    parts = []
    with _bar(len(sources), args.no_progress, "build") as bar:
        if args.workers > 1:
            from encomp._workers import spawn_pool

            with spawn_pool(args.workers) as pool:
                for part in pool.imap(_build_one, jobs):  # ordered: the result does not depend on workers
                    parts.append(part)
                    bar.update(1)
        else:
            for j in jobs:
                parts.append(_build_one(j))
                bar.update(1)
    ds = merge_datasets(parts)
    write_dataset(ds, args.out, source=f"raw={args.raw} logs={len(sources)} seed={args.seed}")
    print(f"wrote {args.out}: {len(ds)} transitions, {len(ds.maps)} frames from {len(sources)} logs")
    return 0
