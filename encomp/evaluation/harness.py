"""Scenario × planner × seed grids in closed loop, resumable, local or on Ray.

Output folder layout::

    OUT/runs.jsonl                 one row per run, appended as each run finishes
    OUT/logs/<scenario>/<planner>/seed<k>.npz   the run's replay log (see encomp.evaluation.log)
    OUT/logs/<scenario>/<planner>/<fault>/seed<k>.npz   the same for a run with a fault
    OUT/summary.json               per scenario × planner: means and 95 % intervals (no fault)
    OUT/faults.json                per scenario × planner × fault: success and the other metrics
    OUT/table.md                   the paper's table layout (metrics × methods × scenarios),
                                   then success per fault when faults were run
    OUT/plots/                     trajectories and metric bar charts
    OUT/worlds/, OUT/families.json, OUT/families.md   with a suite (``encomp eval --suite``): the
                                   generated worlds (encomp.evaluation.suites) and the summary
                                   per family

Re-running with the same ``OUT`` resumes: rows already in ``runs.jsonl`` are kept
and their runs skipped; a torn last line (a kill mid-write) is dropped and redone.
Only the parent process writes ``runs.jsonl``.

Faults (:mod:`encomp.evaluation.faults`) are one more grid axis; every row carries
``fault`` (``"none"`` is the baseline). The resume key is
``scenario|planner|seed`` for the baseline (as before faults existed, so an older
``OUT`` resumes) and ``scenario|planner|seed|fault`` otherwise.
"""
from __future__ import annotations

import json
import math
import os
import signal
import threading
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from encomp._io import write_atomic
from encomp.errors import InputError
from encomp.evaluation.stats import mean_interval, wilson_interval

__all__ = ["EvalJob", "check_grid", "run_grid", "read_rows", "summarize", "summarize_groups", "summarize_faults",
           "markdown_table", "run_one"]


@dataclass(frozen=True)
class EvalJob:
    scenario: str  # name or path
    planner: str
    seed: int
    fault: str = "none"

    @property
    def key(self) -> str:
        base = f"{Path(self.scenario).stem}|{self.planner}|{self.seed}"
        return base if self.fault == "none" else f"{base}|{self.fault}"


def run_one(job: EvalJob, log_dir: str | None, cover_radius_m: float = 3.0, max_time_s: float | None = None,
            perception_sets: tuple[str, ...] = ()) -> dict:
    """Run one job; never raises. Returns the JSONL row.

    ``perception_sets``: ``SUB.FIELD=VALUE`` overrides of the Navigator's
    :class:`~encomp.perception.PerceptionConfig` (as ``encomp perception-eval
    --set``); the row then carries them as ``perception_sets``."""
    from encomp.evaluation.faults import inject_faults
    from encomp.evaluation.log import save_run_log
    from encomp.evaluation.metrics import EvalConfig
    from encomp.evaluation.policies import make_policy
    from encomp.evaluation.runner import run_episode
    from encomp.sim import load_scenario

    row = {"key": job.key, "scenario": Path(job.scenario).stem, "planner": job.planner, "seed": job.seed,
           "fault": job.fault}
    try:
        scn = load_scenario(job.scenario)
        row["scenario"] = scn.name
        if perception_sets and job.planner != "straight-line":
            from encomp.perception import config_with
            from encomp.perception import PerceptionConfig

            row["perception_sets"] = list(perception_sets)
            nav = make_policy(job.planner, perception=config_with(PerceptionConfig(), perception_sets))
        else:
            nav = make_policy(job.planner)
        cfg = getattr(nav, "config", None)
        every = cfg.maps.perceive_every if hasattr(cfg, "maps") else 1  # scan only when it is used
        policy = inject_faults(nav, job.fault, scn, job.seed, max_time_s=max_time_s)
        rec = run_episode(scn, policy, job.seed, EvalConfig(cover_radius_m=cover_radius_m), max_time_s=max_time_s,
                          scan_every=every)
    except Exception as exc:
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}", trace=traceback.format_exc(limit=3))
        return row
    # NaN (no estimate reported) as null: the rows stay standard JSON
    row.update({k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in rec.metrics.as_dict().items()})
    row["status"] = "failed" if rec.error else "ok"
    row["error"] = rec.error
    row["wall_s"] = round(rec.wall_s, 3)
    row["stage_ms_median"] = {k: float(np.median(v)) for k, v in rec.stage_ms.items()}
    row["cycle_ms_median"] = float(np.median(rec.cycle_ms)) if rec.cycle_ms else None
    if policy is not nav:
        row["fault_stats"] = policy.stats()
        row["fault_stats"]["dwa_cycles"] = sum(m == "dwa" for m in rec.mode)
        row["fault_stats"]["stop_cycles"] = sum(m == "stop" for m in rec.mode)
    if log_dir is not None:
        sub = Path(log_dir) / row["scenario"] / job.planner
        path = (sub if job.fault == "none" else sub / job.fault) / f"seed{job.seed}.npz"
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
    write_atomic(path, data[:cut])


#: how :func:`check_grid` names each argument unless told otherwise
_ARGS = {"scenarios": "scenarios", "planners": "planners", "seeds": "seeds", "faults": "faults",
         "perception_sets": "perception_sets", "backend": "backend", "workers": "workers",
         "max_time_s": "max_time_s", "cover_radius_m": "cover_radius_m"}


def check_grid(scenarios: list[str] | None, planners: list[str], seeds: list[int], faults=("none",),
               perception_sets: tuple[str, ...] = (), backend: str = "local", workers: int = 1,
               max_time_s: float | None = None, cover_radius_m: float = 3.0,
               arg_names: dict[str, str] | None = None) -> None:
    """Check every argument of :func:`run_grid` without running anything: each planner is a
    policy name, each scenario loads (an unknown name or a malformed file fails), each fault
    is known, each ``perception_sets`` item sets a :class:`~encomp.perception.PerceptionConfig`
    field to a valid value, two scenario files do not share a name (their rows' key).
    ``scenarios=None`` checks everything else (for scenarios that do not exist yet, e.g. a
    suite's worlds before they are generated).

    ``arg_names`` maps argument names to the names the message shows (e.g. a command's
    ``{"planners": "--planners"}``).

    Raises:
        InputError, ConfigError: naming the argument, the bad value and, for names, the known ones.
    """
    from encomp._validate import check_names
    from encomp.evaluation.checks import check_scenarios
    from encomp.evaluation.faults import FAULT_NAMES, UnknownFaultError
    from encomp.perception import config_with
    from encomp.evaluation.policies import policy_names
    from encomp.perception import PerceptionConfig
    from encomp.sim import scenario_path

    arg = {**_ARGS, **(arg_names or {})}
    check_names(arg["planners"], _as_list(planners), policy_names(), "planner")
    if scenarios is None:
        scenarios = []
    else:
        scenarios = _as_list(scenarios)
        check_scenarios(arg["scenarios"], scenarios)
    first: dict[str, str] = {}
    for spec in scenarios:
        stem = Path(spec).stem
        if stem in first and scenario_path(first[stem]).resolve() != scenario_path(spec).resolve():
            raise InputError(f"{arg['scenarios']}: {str(first[stem])!r} and {str(spec)!r} are different scenario "
                             f"files of one name {stem!r}, which keys their rows; rename one")
        first.setdefault(stem, spec)
    seeds = _as_list(seeds)
    if not seeds:
        raise InputError(f"{arg['seeds']}: give at least one seed")
    for k in seeds:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
            raise InputError(f"{arg['seeds']}: a seed must be an int >= 0, got {k!r}")
    for f in _as_list(faults):
        if not isinstance(f, str) or f not in FAULT_NAMES:
            raise UnknownFaultError(f"{arg['faults']}: unknown fault {f!r} (known: {', '.join(FAULT_NAMES)})")
    config_with(PerceptionConfig(), _as_list(perception_sets), arg=arg["perception_sets"])
    if backend not in ("local", "ray"):
        raise InputError(f"{arg['backend']} must be 'local' or 'ray', got {backend!r}")
    if backend == "ray":
        import importlib.util

        if importlib.util.find_spec("ray") is None:
            raise InputError(f"{arg['backend']} 'ray' needs Ray, which is not installed "
                             "(pip install 'encomp-nav[ray]')")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InputError(f"{arg['workers']} must be an int >= 1, got {workers!r}")
    if max_time_s is not None and not (isinstance(max_time_s, (int, float)) and 0 < max_time_s < math.inf):
        raise InputError(f"{arg['max_time_s']} must be a finite number > 0, got {max_time_s!r}")
    if not (isinstance(cover_radius_m, (int, float)) and 0 < cover_radius_m < math.inf):
        raise InputError(f"{arg['cover_radius_m']} must be a finite number > 0, got {cover_radius_m!r}")


def _as_list(x) -> list:
    """One name (a string or path) or a number as a list of one; any other iterable as a list."""
    return [x] if isinstance(x, (str, os.PathLike, int, np.integer)) else list(x)


def run_grid(scenarios: list[str], planners: list[str], seeds: list[int], out_dir: str | Path,
             backend: str = "local", workers: int = 1, ray_address: str | None = None,
             cover_radius_m: float = 3.0, max_time_s: float | None = None, progress: bool = True,
             write_logs: bool = True, faults: list[str] | tuple[str, ...] = ("none",),
             perception_sets: tuple[str, ...] = ()) -> list[dict]:
    """Run every scenario × planner × fault × seed; append rows as runs finish; return all rows.

    ``perception_sets`` (``SUB.FIELD=VALUE``) override every Navigator's perception config;
    they are not part of the resume key, so give each setting its own ``out_dir``. A job
    given twice runs once.

    Raises:
        InputError, ConfigError: any argument :func:`check_grid` rejects (an unknown planner,
            scenario or fault, a scenario file that does not load, a bad perception setting,
            a bad backend or worker count), before any run and before ``out_dir`` is created.
    """
    scenarios, planners, seeds = _as_list(scenarios), _as_list(planners), _as_list(seeds)
    faults, perception_sets = _as_list(faults), tuple(_as_list(perception_sets))
    check_grid(scenarios, planners, seeds, faults, perception_sets, backend, workers, max_time_s, cover_radius_m)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows_path = out / "runs.jsonl"
    _repair_tail(rows_path)
    done = {r["key"] for r in read_rows(rows_path)}
    jobs = [EvalJob(s, p, int(k), f) for s in scenarios for p in planners for f in faults for k in seeds]
    jobs = list({j.key: j for j in jobs}.values())  # one run per key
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
        pending = {remote.remote(j, log_dir, cover_radius_m, max_time_s, perception_sets): j for j in todo}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                pending.pop(ref)
                _append_row(rows_path, ray.get(ref))
                bar.update(1)
    elif workers == 1:
        for j in todo:
            _append_row(rows_path, run_one(j, log_dir, cover_radius_m, max_time_s, perception_sets))
            bar.update(1)
    else:
        from concurrent.futures import as_completed

        from encomp._workers import spawn_executor

        # SIGTERM (a scheduler, `kill`) ends the pool's workers too: by default only this
        # process would die and the spawned workers would run on. Rows written so far stay.
        # A SIGKILL cannot be caught: the workers watch this process and end with it.
        prev = None
        if threading.current_thread() is threading.main_thread():
            prev = signal.signal(signal.SIGTERM, _exit_on_signal)
        try:
            with spawn_executor(workers) as ex:
                try:
                    futs = [ex.submit(run_one, j, log_dir, cover_radius_m, max_time_s, perception_sets) for j in todo]
                    for f in as_completed(futs):
                        _append_row(rows_path, f.result())
                        bar.update(1)
                except BaseException:
                    for proc in list((getattr(ex, "_processes", None) or {}).values()):
                        proc.terminate()
                    ex.shutdown(wait=False, cancel_futures=True)
                    raise
        finally:
            if prev is not None:
                signal.signal(signal.SIGTERM, prev)
    bar.close()
    return read_rows(rows_path)


def _exit_on_signal(signum, frame):
    raise SystemExit(128 + signum)


# ------------------------------------------------------------------ aggregation
def _ci(x, bounds: tuple[float, float] | None = None) -> dict:
    """Mean and t 95 % interval as a JSON-ready dict (None for undefined values)."""
    m, lo, hi, n = mean_interval(x, bounds)
    return {k: (None if isinstance(v, float) and math.isnan(v) else v)
            for k, v in (("mean", m), ("lo", lo), ("hi", hi), ("n", n))}


def _fault_of(row: dict) -> str:
    return row.get("fault") or "none"  # rows written before faults existed are baseline runs


def summarize(rows: list[dict]) -> dict:
    """Per scenario and planner, over the runs without a fault: success rate (Wilson 95 %),
    and means with t 95 % intervals of navigation time and length (successful runs),
    length over every run that reached the goal (``length_reached_m``), exposure, cover and
    the navigation pose's RMSE (all completed runs). Failed runs (errors) count as unsuccessful."""
    out: dict = {}
    for r in rows:
        if _fault_of(r) == "none":
            out.setdefault(r["scenario"], {}).setdefault(r["planner"], []).append(r)
    summ: dict = {}
    for scn, by_p in sorted(out.items()):
        for p, rs in sorted(by_p.items()):
            summ.setdefault(scn, {})[p] = _summary_of(rs)
    return summ


def summarize_groups(rows: list[dict], group_of: dict[str, str]) -> dict:
    """:func:`summarize` with the scenarios pooled into groups (e.g. a suite's families):
    ``{group: {planner: summary}}`` over the runs without a fault; ``group_of`` maps each
    scenario name to its group (a scenario not in it is its own group)."""
    out: dict = {}
    for r in rows:
        if _fault_of(r) == "none":
            g = group_of.get(r["scenario"], r["scenario"])
            out.setdefault(g, {}).setdefault(r["planner"], []).append(r)
    return {g: {p: _summary_of(rs) for p, rs in sorted(by_p.items())} for g, by_p in sorted(out.items())}


def summarize_faults(rows: list[dict]) -> dict:
    """``{scenario: {planner: {fault: summary}}}`` (the :func:`summarize` fields per fault,
    ``none`` included), or ``{}`` when no run had a fault."""
    if all(_fault_of(r) == "none" for r in rows):
        return {}
    out: dict = {}
    for r in rows:
        out.setdefault(r["scenario"], {}).setdefault(r["planner"], {}).setdefault(_fault_of(r), []).append(r)
    from encomp.evaluation.faults import FAULT_NAMES

    order = {f: k for k, f in enumerate(FAULT_NAMES)}
    return {scn: {p: {f: _summary_of(by_f[f]) for f in sorted(by_f, key=lambda f: order.get(f, 99))}
                  for p, by_f in sorted(by_p.items())} for scn, by_p in sorted(out.items())}


def _summary_of(rs: list[dict]) -> dict:
    """The summary fields of one group of rows (see :func:`summarize`)."""
    n = len(rs)
    ok = [r for r in rs if r.get("status") == "ok"]
    succ = [r for r in ok if r.get("success")]
    lo, hi = wilson_interval(len(succ), n)
    return {
        "runs": n, "errors": n - len(ok),
        "success_pct": {"mean": 100.0 * len(succ) / n if n else None, "lo": 100 * lo, "hi": 100 * hi, "n": n},
        "time_s": _ci([r["time_s"] for r in succ], (0.0, math.inf)),
        "length_m": _ci([r["length_m"] for r in succ], (0.0, math.inf)),
        # every run that reached the goal, detected or not: the reference of the length
        # ratio against ``shortest``, which is seen on the way and never succeeds
        "length_reached_m": _ci([r["length_m"] for r in ok if r.get("reached_goal")], (0.0, math.inf)),
        "exposure_pct": _ci([r["exposure_pct"] for r in ok], (0.0, 100.0)),
        "cover_pct": _ci([r["cover_pct"] for r in ok], (0.0, 100.0)),
        "pose_rmse_m": _ci([r.get("pose_rmse_m") for r in ok], (0.0, math.inf)),
        "detected_pct": 100.0 * sum(bool(r.get("detected")) for r in ok) / max(len(ok), 1),
        "collided_pct": 100.0 * sum(bool(r.get("collided")) for r in ok) / max(len(ok), 1),
        "timed_out_pct": 100.0 * sum(bool(r.get("timed_out")) for r in ok) / max(len(ok), 1),
        "cycle_ms_median": float(np.median([r["cycle_ms_median"] for r in ok if r.get("cycle_ms_median") is not None]))
        if any(r.get("cycle_ms_median") is not None for r in ok) else None,
    }


_METRICS = [("success_pct", "Success rate (%) ↑"), ("time_s", "Navigation time (s) ↓"),
            ("length_m", "Trajectory length (m) ↓"), ("length_reached_m", "Length, all runs at the goal (m)"),
            ("exposure_pct", "Threat exposure (%) ↓"),
            ("cover_pct", "Cover utilization (%) ↑"), ("pose_rmse_m", "Localization RMSE (m) ↓")]


def _fmt(d: dict) -> str:
    if d is None or d.get("mean") is None:
        return "–"
    if d.get("lo") is None:
        return f"{d['mean']:.1f}"
    return f"{d['mean']:.1f} [{d['lo']:.1f}, {d['hi']:.1f}]"


def markdown_table(summary: dict, faults: dict | None = None) -> str:
    """The paper's table: metrics × methods, one block per scenario; 95 % intervals in brackets.
    With ``faults`` (:func:`summarize_faults`), a section of success per fault follows."""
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
    if faults:
        lines += ["", _fault_table(faults)]
    return "\n".join(lines) + "\n"


def _fault_table(faults: dict) -> str:
    """Success per fault (rows: scenario × planner; columns: faults, ``none`` the baseline)."""
    from encomp.evaluation.faults import FAULT_NAMES

    names = [f for f in FAULT_NAMES if any(f in by_f for by_p in faults.values() for by_f in by_p.values())]
    lines = ["### Success per fault", "",
             "Success rate (%) [95 % interval]; below it: collided / detected / timed-out / errored runs out of all runs.", "",
             "| Scenario | Planner | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for scn, by_p in faults.items():
        for k, (p, by_f) in enumerate(by_p.items()):
            cells = []
            for f in names:
                d = by_f.get(f)
                if d is None:
                    cells.append("–")
                    continue
                ok = d["runs"] - d["errors"]
                col = round(d["collided_pct"] * ok / 100)
                det = round(d["detected_pct"] * ok / 100)
                late = round(d.get("timed_out_pct", 0.0) * ok / 100)
                cells.append(f"{_fmt(d['success_pct'])}<br>{col} / {det} / {late} / {d['errors']} of {d['runs']}")
            lines.append(f"| {scn if k == 0 else ''} | {p} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
