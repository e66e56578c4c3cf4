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
``meta_json``       bytes           JSON header (UTF-8), below
==================  ==============  =====================================================

The header (``RunLog.meta``): ``scenario`` (its name), ``scenario_toml`` (the whole
scenario as TOML, :func:`encomp.sim.scenario_to_toml`) and ``scenario_source`` (where
it was loaded from), ``policy`` (its name) and ``policy_config``
(:func:`encomp.evaluation.runner.policy_config`), ``seed``, ``encomp_version``,
``error``, ``metrics``, ``wall_s``, ``stage_ms_median`` and ``format``
(``encomp-runlog/2``). A log thus replays with nothing else: :meth:`RunLog.scenario`
rebuilds the scenario from it. Logs of format ``encomp-runlog/1`` carry only the
scenario's name; their scenario is looked up by that name.
"""
from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from encomp import __version__
from encomp._io import write_atomic
from encomp.errors import InputError, ScenarioError
from encomp.sim import Scenario, load_scenario, parse_scenario_text, scenario_to_toml

__all__ = ["save_run_log", "load_run_log", "RunLog", "FORMAT"]

FORMAT = "encomp-runlog/2"


def _json_default(o):
    """JSON for what ``dataclasses.asdict`` may leave: numpy scalars and arrays; else the repr."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return repr(o)


def save_run_log(rec, path: str | Path) -> Path:
    """Write a :class:`~encomp.evaluation.runner.RunRecord` atomically to ``path`` (.npz).

    The header carries the scenario (``rec.scenario_spec`` as TOML), the policy's
    configuration, the seed and the library version (see the module docstring). A
    scenario the TOML schema cannot express is left out, with the reason in
    ``meta["scenario_error"]`` (the log is still written)."""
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
    meta = {"scenario": rec.scenario, "policy": rec.policy, "seed": rec.seed, "encomp_version": __version__,
            "policy_config": rec.policy_config, "error": rec.error,
            "metrics": rec.metrics.as_dict() if rec.metrics else None, "wall_s": rec.wall_s,
            "stage_ms_median": {k: float(np.median(v)) for k, v in rec.stage_ms.items()}, "format": FORMAT}
    scn = getattr(rec, "scenario_spec", None)
    if scn is not None:
        try:
            meta["scenario_toml"] = scenario_to_toml(scn)
            meta["scenario_source"] = scn.source
        except ScenarioError as exc:
            meta["scenario_error"] = str(exc)
    arrs["meta_json"] = np.frombuffer(json.dumps(meta, default=_json_default).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrs)
    return write_atomic(path, buf.getvalue())


@dataclass(frozen=True)
class RunLog:
    """A run log as read back: the JSON header ``meta``, the ``arrays`` (module
    docstring) and the ``path`` it was read from (None for one built in memory)."""

    meta: dict
    arrays: dict
    path: Path | None = None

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

    def scenario(self, override: str | Path | None = None) -> Scenario:
        """The run's :class:`~encomp.sim.Scenario`.

        ``override`` (a bundled name or a scenario file) wins when given. Otherwise the
        scenario the log carries (equal to the one the run had, ``source`` included), and
        for a log without one (format ``encomp-runlog/1``) the scenario found by its
        recorded name (bundled, or a path). Raises :class:`~encomp.errors.InputError`
        naming the log file and the scenario when there is none to be had.
        """
        where = f"run log {self.path}" if self.path is not None else "run log"
        if override is not None:
            return load_scenario(override)
        text = self.meta.get("scenario_toml")
        if isinstance(text, str):
            try:
                return parse_scenario_text(text, source=str(self.meta.get("scenario_source") or f"{where}:scenario"))
            except ScenarioError as exc:
                raise InputError(f"{where}: its embedded scenario does not load ({exc})") from None
        name = self.meta.get("scenario")
        why = self.meta.get("scenario_error") or "written by an older encomp that stored only the scenario's name"
        if not isinstance(name, str) or not name:
            raise InputError(f"{where}: carries no scenario ({why}) and no scenario name")
        try:
            return load_scenario(name)
        except ScenarioError as exc:
            raise InputError(f"{where}: carries no scenario ({why}), and scenario {name!r} cannot be found "
                             f"({exc}); pass the scenario file (e.g. encomp replay RUN --scenario FILE)") from None


def load_run_log(path: str | Path) -> RunLog:
    """Read a run log (never unpickles). Raises ``FileNotFoundError`` for a missing file
    and :class:`~encomp.errors.InputError` naming the file for one that is no run log."""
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
    try:
        meta = json.loads(arrays.pop("meta_json").tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"run log {path}: field 'meta_json' is not JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise InputError(f"run log {path}: field 'meta_json' must be a JSON object, got {type(meta).__name__}")
    return RunLog(meta, arrays, path)
