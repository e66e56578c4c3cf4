"""Evaluation harness: resumable rows, failures recorded, metrics, backends."""
import json
from pathlib import Path

import numpy as np
import pytest

from encomp.evaluation import EvalConfig, compute_metrics, run_episode
from encomp.evaluation.harness import markdown_table, read_rows, run_grid, summarize
from encomp.evaluation.log import load_run_log
from encomp.evaluation.policies import StraightLinePolicy
from encomp.sim import load_scenario, scenario_path

FAST = dict(max_time_s=4.0, progress=False)


def test_metrics_hand_case():
    t = np.arange(5) * 0.1
    xy = np.column_stack([np.arange(5) * 0.1, np.zeros(5)])
    m = compute_metrics(t, xy, [True, True, False, False, False], [0.5, 5.0, 5.0, 1.0, 9.0], True, False, False, False,
                        EvalConfig(cover_radius_m=2.0))
    # the last sample closes the run: 4 intervals of 0.1 s; exposed 2 of 4, in cover 2 of 4
    assert m.success and m.exposure_pct == pytest.approx(50.0) and m.cover_pct == pytest.approx(50.0)
    assert m.length_m == pytest.approx(0.4) and m.time_s == pytest.approx(0.4)
    assert not compute_metrics(t, xy, [False] * 5, [9.0] * 5, True, False, True, False).success  # detected


def test_pose_error_against_truth():
    t = np.arange(4) * 0.1
    xy = np.zeros((4, 2))
    est = np.array([[0.0, 0.0], [3.0, 4.0], [np.nan, np.nan], [0.0, 0.0]])  # one 5 m error, one step without
    m = compute_metrics(t, xy, [False] * 4, [9.0] * 4, True, False, False, False, est_xy_m=est)
    assert m.pose_rmse_m == pytest.approx(np.sqrt(25.0 / 3)) and m.pose_max_err_m == pytest.approx(5.0)
    assert np.isnan(compute_metrics(t, xy, [False] * 4, [9.0] * 4, True, False, False, False).pose_rmse_m)


def test_summary_lengths_over_successes_and_over_runs_at_the_goal():
    base = dict(scenario="s", planner="p", fault="none", status="ok", time_s=10.0, exposure_pct=0.0, cover_pct=0.0,
                detected=False, collided=False, timed_out=False, cycle_ms_median=None, pose_rmse_m=None)
    rows = [dict(base, seed=0, success=True, reached_goal=True, length_m=100.0),
            dict(base, seed=1, success=False, reached_goal=True, detected=True, length_m=80.0),  # seen, at the goal
            dict(base, seed=2, success=False, reached_goal=False, timed_out=True, length_m=30.0)]
    s = summarize(rows)["s"]["p"]
    assert s["length_m"]["mean"] == 100.0 and s["length_reached_m"]["mean"] == pytest.approx(90.0)
    assert s["pose_rmse_m"]["mean"] is None  # no estimate reported: no figure, not zero


def test_resume_never_duplicates_or_loses_rows(tmp_path):
    out = tmp_path / "ev"
    rows = run_grid(["urban"], ["straight-line"], [0, 1], out, **FAST)
    assert [r["key"] for r in rows] == ["urban|straight-line|0", "urban|straight-line|1"]
    # a kill mid-write leaves a torn last line: it is dropped and that run redone
    p = out / "runs.jsonl"
    lines = p.read_text().splitlines()
    p.write_text(lines[0] + "\n" + lines[1][: len(lines[1]) // 2])
    rows2 = run_grid(["urban"], ["straight-line"], [0, 1, 2], out, **FAST)
    keys = [r["key"] for r in rows2]
    assert sorted(keys) == ["urban|straight-line|0", "urban|straight-line|1", "urban|straight-line|2"]
    assert len(keys) == len(set(keys))
    again = run_grid(["urban"], ["straight-line"], [0, 1, 2], out, **FAST)
    assert len(again) == 3
    # the same seed gives the same row when redone
    r1 = next(r for r in rows if r["seed"] == 1)
    r1b = next(r for r in rows2 if r["seed"] == 1)
    assert r1["exposure_pct"] == r1b["exposure_pct"] and r1["length_m"] == r1b["length_m"]


def test_failures_are_recorded_and_evaluation_goes_on(tmp_path, monkeypatch):
    from encomp.evaluation import policies

    make = policies.make_policy
    monkeypatch.setattr(policies, "make_policy",
                        lambda name, **kw: Exploding() if name == "shortest" else make(name, **kw))
    rows = run_grid(["urban"], ["shortest", "straight-line"], [0], tmp_path / "ev", **FAST)
    by = {r["key"]: r for r in rows}
    assert by["urban|shortest|0"]["status"] == "failed" and by["urban|shortest|0"]["error"] == "RuntimeError: boom"
    assert by["urban|straight-line|0"]["status"] == "ok"
    table = markdown_table(summarize(rows))
    assert "Threat exposure" in table and "straight-line" in table


@pytest.mark.parametrize("grid, match", [
    (dict(planners=["straight-line", "bogus"]),
     r"^planners: unknown planner 'bogus' \(known: straight-line, .*encomp"),
    (dict(scenarios=["urban", "no-such-world"]), r"^scenarios: no-such-world: .*\(known names: .*urban"),
    (dict(scenarios=["urban", "BROKEN"]), r"^scenarios: .*broken\.toml: field '<toml>': malformed TOML"),
    (dict(faults=["none", "nope"]), r"^faults: unknown fault 'nope' \(known: none, gps-dropout"),
    (dict(planners=[]), r"^planners: give at least one planner"),
    (dict(seeds=[0, -1]), r"^seeds: a seed must be an int >= 0, got -1"),
])
def test_every_name_is_checked_before_any_run(tmp_path, grid, match):
    from encomp.errors import InputError

    broken = tmp_path / "broken.toml"
    broken.write_text("[world\n")
    args = dict(scenarios=["urban"], planners=["straight-line"], seeds=[0], faults=["none"])
    args.update(grid)
    args["scenarios"] = [str(broken) if s == "BROKEN" else s for s in args["scenarios"]]
    with pytest.raises(InputError, match=match):
        run_grid(args.pop("scenarios"), args.pop("planners"), args.pop("seeds"), tmp_path / "ev", **args, **FAST)
    assert not (tmp_path / "ev").exists()  # no rows, no folder


def test_a_job_given_twice_runs_once_and_two_scenario_files_of_one_name_fail(tmp_path):
    from encomp.errors import InputError

    rows = run_grid(["urban", "urban"], ["straight-line", "straight-line"], [0, 0], tmp_path / "ev",
                    write_logs=False, max_time_s=1.0, progress=False)
    assert [r["key"] for r in rows] == ["urban|straight-line|0"]
    own = tmp_path / "mine" / "urban.toml"  # another file, the same name: its rows would be taken for urban's
    own.parent.mkdir()
    own.write_text(scenario_path("urban").read_text())
    with pytest.raises(InputError, match=r"^scenarios: 'urban' and '.*mine/urban\.toml' are different"):
        run_grid(["urban", str(own)], ["straight-line"], [0], tmp_path / "ev2", **FAST)
    assert not (tmp_path / "ev2").exists()


class Exploding(StraightLinePolicy):
    name = "exploding"

    def act(self, obs):
        if obs.t_s > 0.5:
            raise RuntimeError("boom")
        return super().act(obs)


def test_policy_exception_is_recorded_not_raised():
    rec = run_episode(load_scenario("urban"), Exploding(), seed=0, max_time_s=3.0)
    assert rec.error == "RuntimeError: boom" and not rec.metrics.success and len(rec.t_s) >= 5


def test_run_log_round_trip(tmp_path):
    rows = run_grid(["urban"], ["straight-line"], [0], tmp_path / "ev", **FAST)
    log = load_run_log(rows[0]["log"])
    assert log.meta["scenario"] == "urban" and log["pose"].shape[1] == 3
    assert log["exposed"].shape == log["t_s"].shape
    assert log.meta["metrics"]["exposure_pct"] == pytest.approx(rows[0]["exposure_pct"])


def test_ray_backend_rows_equal_local(tmp_path):
    pytest.importorskip("ray", reason="Ray is an optional extra ('ray'); CI installs it")
    local = run_grid(["urban"], ["straight-line"], [0, 1], tmp_path / "a", write_logs=False, **FAST)
    ray_rows = run_grid(["urban"], ["straight-line"], [0, 1], tmp_path / "b", backend="ray", workers=2,
                        write_logs=False, **FAST)
    strip = lambda rs: sorted(({k: v for k, v in r.items() if k not in ("wall_s", "cycle_ms_median", "stage_ms_median")}
                               for r in rs), key=lambda r: r["key"])
    assert strip(local) == strip(ray_rows)


def test_encomp_phi_ablation_is_encomp_without_the_critic():
    from encomp.evaluation.policies import make_policy, policy_names

    assert "encomp-phi" in policy_names()
    nav = make_policy("encomp-phi")
    assert nav.name == "encomp-phi" and nav.config.planner == "encomp" and not nav.config.use_critic
    assert make_policy("encomp").config.use_critic


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to list child processes (Linux)")
def test_sigterm_to_eval_ends_its_workers(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    code = ("from encomp.evaluation.harness import run_grid; "
            f"run_grid(['urban'], ['straight-line'], [0, 1, 2, 3], {str(tmp_path / 'ev')!r}, workers=2, progress=False)")
    parent = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=str(Path.cwd())))

    def children():
        kids = []
        for d in Path("/proc").iterdir():
            try:
                if d.name.isdigit() and int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == parent.pid:
                    kids.append(int(d.name))
            except (OSError, ValueError, IndexError):
                pass  # the process ended while being read
        return kids

    t0 = time.monotonic()
    kids: list[int] = []
    while time.monotonic() - t0 < 60 and len(kids) < 2:  # the two spawned workers are up
        kids = [k for k in children() if "spawn_main" in _cmdline(k)]
        time.sleep(0.2)
    assert len(kids) >= 2, "the pool's workers never started"
    parent.send_signal(signal.SIGTERM)
    parent.wait(timeout=30)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(Path(f"/proc/{k}").exists() for k in kids):
        time.sleep(0.2)
    alive = [k for k in kids if _cmdline(k)]  # gone, or a zombie (empty cmdline)
    assert not alive, f"workers still running after SIGTERM: {alive}"


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="ignore")
    except OSError:
        return ""


def test_perception_sets_reach_the_navigator_and_bad_keys_fail_first(tmp_path, monkeypatch):
    from encomp.errors import ConfigError, InputError
    from encomp.evaluation import policies

    seen = []
    make = policies.make_policy

    def spy(name, **kw):
        nav = make(name, **kw)
        seen.append(nav.config.maps.perception)
        return nav

    monkeypatch.setattr(policies, "make_policy", spy)
    sets = ("cover.facade_link_m=2.0", "traversability.completion_blocks=false")
    rows = run_grid(["urban"], ["encomp"], [0], tmp_path / "ev", write_logs=False, perception_sets=sets,
                    max_time_s=0.3, progress=False)
    assert rows[0]["status"] == "ok" and rows[0]["perception_sets"] == list(sets)
    assert seen[0].cover.facade_link_m == 2.0 and seen[0].traversability.completion_blocks is False
    for bad, err in (("cover.no_such_field=1", InputError), ("cover.facade_link_m=-1", ConfigError)):
        with pytest.raises(err, match="facade_link_m|no_such_field"):
            run_grid(["urban"], ["encomp"], [0], tmp_path / "bad", perception_sets=(bad,), **FAST)
        assert not (tmp_path / "bad" / "runs.jsonl").exists()  # failed before any run
