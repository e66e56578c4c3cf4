"""Replay logs of closed-loop runs: NPZ (no pickles) with a JSON header.

Arrays (N steps, M threats, P kept plans):

==================  ==============  =====================================================
``t_s``             (N,)            step time, s
``pose``            (N, 3)          true x, y (m), yaw (rad), world frame
``est_pose``        (N, 3)          the robot's own estimate (NaN when the policy gave none)
``cmd``             (N, 2)          commanded v (m/s), ω (rad/s)
``exposed``         (N,)            ground truth: some threat sees the robot
``in_sight``        (N, M)          ground truth per threat
``threat_xy``       (N, M, 2)       true threat positions
``cover_clearance`` (N,)            distance to the nearest true cover footprint, m
``mode``            (N,)            index into ``MODES`` (track, mpc, dwa, stop, error, replan)
``cycle_ms``        (N,)            policy time per cycle
``plan_t``          (P,)            time of each kept plan
``chosen_xy``/``chosen_off``        the chosen paths, flattened; path p is ``chosen_xy[off[p]:off[p+1]]``
``cand_xy``/``cand_off``/``cand_plan``   candidate paths, flattened; ``cand_plan`` their plan index
``map_<layer>``     (P, nx, ny)     float16 map snapshots (fused maps, φ, belief) on the plan's grid
``map_origin``      (P, 2), ``map_res`` (P,)
``meta_json``       bytes           scenario, policy, seed, metrics, error, stage timings
==================  ==============  =====================================================
"""
from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from encomp.errors import InputError

__all__ = ["save_run_log", "load_run_log", "RunLog"]


def save_run_log(rec, path: str | Path) -> Path:
    """Write a :class:`~encomp.evaluation.runner.RunRecord` atomically to ``path`` (.npz)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrs = rec.arrays()
    plans = rec.plans
    arrs["plan_t"] = np.asarray([p.t_s for p in plans], float)
    ch = [np.asarray(p.chosen_xy, float).reshape(-1, 2) for p in plans]
    arrs["chosen_off"] = np.concatenate([[0], np.cumsum([len(c) for c in ch])]).astype(np.int64)
    arrs["chosen_xy"] = np.vstack(ch) if ch else np.zeros((0, 2))
    cands, cplan = [], []
    for i, p in enumerate(plans):
        for c in p.candidates_xy:
            cands.append(np.asarray(c, float).reshape(-1, 2))
            cplan.append(i)
    arrs["cand_off"] = np.concatenate([[0], np.cumsum([len(c) for c in cands])]).astype(np.int64)
    arrs["cand_xy"] = np.vstack(cands) if cands else np.zeros((0, 2))
    arrs["cand_plan"] = np.asarray(cplan, np.int64)
    names = sorted(set.intersection(*[set(p.maps) for p in plans])) if plans else []
    for name in names:
        shapes = {p.maps[name].shape for p in plans}
        if len(shapes) == 1:
            arrs[f"map_{name}"] = np.stack([p.maps[name] for p in plans]).astype(np.float16)
    arrs["map_origin"] = np.asarray([p.grid_origin_m for p in plans], float).reshape(-1, 2)
    arrs["map_res"] = np.asarray([p.grid_resolution_m for p in plans], float)
    meta = {"scenario": rec.scenario, "policy": rec.policy, "seed": rec.seed, "error": rec.error,
            "metrics": rec.metrics.as_dict() if rec.metrics else None, "wall_s": rec.wall_s,
            "stage_ms_median": {k: float(np.median(v)) for k, v in rec.stage_ms.items()}, "format": "encomp-runlog/1"}
    arrs["meta_json"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrs)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(buf.getvalue())
    os.replace(tmp, path)
    return path


@dataclass(frozen=True)
class RunLog:
    meta: dict
    arrays: dict

    def __getitem__(self, k: str) -> np.ndarray:
        return self.arrays[k]

    @property
    def n_plans(self) -> int:
        return len(self.arrays["plan_t"])

    def chosen(self, p: int) -> np.ndarray:
        o = self.arrays["chosen_off"]
        return self.arrays["chosen_xy"][o[p]:o[p + 1]]

    def candidates(self, p: int) -> list[np.ndarray]:
        o, cp = self.arrays["cand_off"], self.arrays["cand_plan"]
        return [self.arrays["cand_xy"][o[i]:o[i + 1]] for i in np.flatnonzero(cp == p)]

    def map_names(self) -> list[str]:
        return [k[4:] for k in self.arrays if k.startswith("map_") and k not in ("map_origin", "map_res")]


def load_run_log(path: str | Path) -> RunLog:
    """Read a run log (never unpickles)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise
    except Exception as exc:
        raise InputError(f"run log {path}: not a readable encomp run log ({type(exc).__name__}: {exc})") from None
    if "meta_json" not in arrays:
        raise InputError(f"run log {path}: missing field 'meta_json' (not an encomp run log)")
    meta = json.loads(arrays.pop("meta_json").tobytes().decode())
    return RunLog(meta, arrays)
