"""Scenario × planner × seed grids in closed loop, resumable, local or on Ray.

Output folder layout::

    OUT/runs.jsonl                 one row per run, appended as each run finishes
    OUT/logs/<scenario>/<planner>/seed<k>.npz   the run's replay log (see encomp.evaluation.log)
    OUT/summary.json               per scenario × planner: means and 95 % intervals
    OUT/table.md                   the paper's table layout (metrics × methods × scenarios)
    OUT/plots/                     trajectories and metric bar charts

Re-running with the same ``OUT`` resumes: rows already in ``runs.jsonl`` are kept
and their runs skipped; a torn last line (a kill mid-write) is dropped and redone.
Only the parent process writes ``runs.jsonl``.
"""
from __future__ import annotations

import json
import math
import os
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from encomp.errors import InputError

__all__ = ["EvalJob", "run_grid", "read_rows", "summarize", "markdown_table", "run_one"]


@dataclass(frozen=True)
class EvalJob:
    scenario: str  # name or path
    planner: str
    seed: int

    @property
    def key(self) -> str:
        return f"{Path(self.scenario).stem}|{self.planner}|{self.seed}"


def run_one(job: EvalJob, log_dir: str | None, cover_radius_m: float = 3.0, max_time_s: float | None = None) -> dict:
    """Run one job; never raises. Returns the JSONL row."""
    from encomp.evaluation.log import save_run_log
    from encomp.evaluation.metrics import EvalConfig
    from encomp.evaluation.policies import make_policy
    from encomp.evaluation.runner import run_episode
    from encomp.sim import load_scenario

    row = {"key": job.key, "scenario": Path(job.scenario).stem, "planner": job.planner, "seed": job.seed}
    try:
        scn = load_scenario(job.scenario)
        row["scenario"] = scn.name
        policy = make_policy(job.planner)
        every = getattr(getattr(policy, "config", None), "perceive_every", 1)  # scan only when it is used
        rec = run_episode(scn, policy, job.seed, EvalConfig(cover_radius_m=cover_radius_m), max_time_s=max_time_s,
                          scan_every=every)
    except Exception as exc:
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}", trace=traceback.format_exc(limit=3))
        return row
    row.update(rec.metrics.as_dict())
    row["status"] = "failed" if rec.error else "ok"
    row["error"] = rec.error
    row["wall_s"] = round(rec.wall_s, 3)
    row["stage_ms_median"] = {k: float(np.median(v)) for k, v in rec.stage_ms.items()}
    row["cycle_ms_median"] = float(np.median(rec.cycle_ms)) if rec.cycle_ms else None
    if log_dir is not None:
        path = Path(log_dir) / row["scenario"] / job.planner / f"seed{job.seed}.npz"
        save_run_log(rec, path)
        row["log"] = str(path)
    return row


def read_rows(path: Path) -> list[dict]:
    """Rows of a ``runs.jsonl``; a torn (unparsable) last line is ignored."""
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


def _append_row(path: Path, row: dict) -> None:
    with open(path, "a") as f:
        f.write(json.dumps(row, sort_keys=True) + "\n")
        f.flush()
        os.fsync(f.fileno())


def _repair_tail(path: Path) -> None:
    """Drop a torn last line so appends start on a fresh line."""
    if not path.exists() or path.stat().st_size == 0:
        return
    data = path.read_bytes()
    if data.endswith(b"\n"):
        return
    cut = data.rfind(b"\n") + 1
    tmp = path.with_suffix(".jsonl.tmp")
    tmp.write_bytes(data[:cut])
    os.replace(tmp, path)


def run_grid(scenarios: list[str], planners: list[str], seeds: list[int], out_dir: str | Path,
             backend: str = "local", workers: int = 1, ray_address: str | None = None,
             cover_radius_m: float = 3.0, max_time_s: float | None = None, progress: bool = True,
             write_logs: bool = True) -> list[dict]:
    """Run every scenario × planner × seed; append rows as runs finish; return all rows."""
    if backend not in ("local", "ray"):
        raise InputError(f"backend must be 'local' or 'ray', got {backend!r}")
    if workers < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows_path = out / "runs.jsonl"
    _repair_tail(rows_path)
    done = {r["key"] for r in read_rows(rows_path)}
    jobs = [EvalJob(s, p, int(k)) for s in scenarios for p in planners for k in seeds]
    todo = [j for j in jobs if j.key not in done]
    log_dir = str(out / "logs") if write_logs else None
    from tqdm import tqdm

    bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc="eval", unit="run", disable=not progress)
    if backend == "ray":
        import ray

        if not ray.is_initialized():
            ray.init(address=ray_address, num_cpus=None if ray_address else workers, include_dashboard=False,
                     log_to_driver=False, ignore_reinit_error=True)
        remote = ray.remote(run_one)
        pending = {remote.remote(j, log_dir, cover_radius_m, max_time_s): j for j in todo}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                pending.pop(ref)
                _append_row(rows_path, ray.get(ref))
                bar.update(1)
    elif workers == 1:
        for j in todo:
            _append_row(rows_path, run_one(j, log_dir, cover_radius_m, max_time_s))
            bar.update(1)
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
            futs = [ex.submit(run_one, j, log_dir, cover_radius_m, max_time_s) for j in todo]
            for f in as_completed(futs):
                _append_row(rows_path, f.result())
                bar.update(1)
    bar.close()
    return read_rows(rows_path)


# ------------------------------------------------------------------ aggregation
def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def _mean_ci(x: list[float], bounds: tuple[float, float] | None = None) -> dict:
    """Mean and t 95 % interval; ``bounds`` clips the interval to the metric's range."""
    a = np.asarray([v for v in x if v is not None and math.isfinite(v)], dtype=float)
    if len(a) == 0:
        return {"mean": None, "lo": None, "hi": None, "n": 0}
    m = float(a.mean())
    if len(a) < 2:
        return {"mean": m, "lo": None, "hi": None, "n": 1}
    from scipy import stats

    h = float(stats.t.ppf(0.975, len(a) - 1) * a.std(ddof=1) / math.sqrt(len(a)))
    lo, hi = m - h, m + h
    if bounds is not None:
        lo, hi = max(lo, bounds[0]), min(hi, bounds[1])
    return {"mean": m, "lo": lo, "hi": hi, "n": int(len(a))}


def summarize(rows: list[dict]) -> dict:
    """Per scenario and planner: success rate (Wilson 95 %), and means with t 95 %
    intervals of navigation time and length (successful runs), exposure and cover
    (all completed runs). Failed runs (errors) count as unsuccessful."""
    out: dict = {}
    for r in rows:
        out.setdefault(r["scenario"], {}).setdefault(r["planner"], []).append(r)
    summ: dict = {}
    for scn, by_p in sorted(out.items()):
        for p, rs in sorted(by_p.items()):
            n = len(rs)
            ok = [r for r in rs if r.get("status") == "ok"]
            succ = [r for r in ok if r.get("success")]
            lo, hi = _wilson(len(succ), n)
            summ.setdefault(scn, {})[p] = {
                "runs": n, "errors": n - len(ok),
                "success_pct": {"mean": 100.0 * len(succ) / n if n else None, "lo": 100 * lo, "hi": 100 * hi, "n": n},
                "time_s": _mean_ci([r["time_s"] for r in succ], (0.0, math.inf)),
                "length_m": _mean_ci([r["length_m"] for r in succ], (0.0, math.inf)),
                "exposure_pct": _mean_ci([r["exposure_pct"] for r in ok], (0.0, 100.0)),
                "cover_pct": _mean_ci([r["cover_pct"] for r in ok], (0.0, 100.0)),
                "detected_pct": 100.0 * sum(bool(r.get("detected")) for r in ok) / max(len(ok), 1),
                "collided_pct": 100.0 * sum(bool(r.get("collided")) for r in ok) / max(len(ok), 1),
                "cycle_ms_median": float(np.median([r["cycle_ms_median"] for r in ok if r.get("cycle_ms_median") is not None]))
                if any(r.get("cycle_ms_median") is not None for r in ok) else None,
            }
    return summ


_METRICS = [("success_pct", "Success rate (%) ↑"), ("time_s", "Navigation time (s) ↓"),
            ("length_m", "Trajectory length (m) ↓"), ("exposure_pct", "Threat exposure (%) ↓"),
            ("cover_pct", "Cover utilization (%) ↑")]


def _fmt(d: dict) -> str:
    if d is None or d.get("mean") is None:
        return "–"
    if d.get("lo") is None:
        return f"{d['mean']:.1f}"
    return f"{d['mean']:.1f} [{d['lo']:.1f}, {d['hi']:.1f}]"


def markdown_table(summary: dict) -> str:
    """The paper's table: metrics × methods, one block per scenario; 95 % intervals in brackets."""
    planners = sorted({p for s in summary.values() for p in s})
    lines = ["| Scenario | Metric | " + " | ".join(planners) + " |", "|---|---|" + "---|" * len(planners)]
    for scn, by_p in summary.items():
        for k, (key, label) in enumerate(_METRICS):
            cells = [_fmt(by_p[p][key]) if p in by_p else "–" for p in planners]
            lines.append(f"| {scn if k == 0 else ''} | {label} | " + " | ".join(cells) + " |")
    runs = {p: sum(by.get(p, {}).get("runs", 0) for by in summary.values()) for p in planners}
    lines.append("")
    lines.append("Runs per planner: " + ", ".join(f"{p}: {n}" for p, n in runs.items())
                 + ". Time and length over successful runs; exposure and cover over all completed runs.")
    return "\n".join(lines) + "\n"
