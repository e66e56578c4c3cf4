"""Fault injection: each fault is really injected, the loop degrades safely and recovers,
fault is a resumable grid axis, unknown names are typed errors."""
import math

from types import SimpleNamespace

import numpy as np
import pytest

from encomp.control import SafetySupervisor
from encomp.errors import ConfigError, InputError
from encomp.evaluation import run_episode
from encomp.evaluation.faults import (FAULT_NAMES, FailingMpc, FaultConfig, FaultInjector, FaultSchedule,
                                      UnknownFaultError, fault_horizon_s, inject_faults, parse_faults)
from encomp.evaluation.harness import EvalJob, markdown_table, run_grid, run_one, summarize, summarize_faults
from encomp.evaluation.policies import StraightLinePolicy
from encomp.types import MissionContext, Observation
from encomp.navigator import Navigator
from encomp.sim import Simulator, load_scenario


@pytest.fixture(scope="module")
def urban():
    return load_scenario("urban")


class Recorder(StraightLinePolicy):
    """Drives at the goal and records what it was shown."""

    name = "recorder"

    def reset(self, context):
        super().reset(context)
        self.seen = []

    def act(self, obs):
        self.seen.append((obs.t_s, bool(obs.gps.available), obs.scan is not None))
        return super().act(obs)


# ------------------------------------------------------------------ names and schedules
def test_unknown_fault_is_a_typed_error_naming_it(tmp_path):
    with pytest.raises(UnknownFaultError, match="gps-outage"):
        parse_faults("gps-dropout,gps-outage")
    assert issubclass(UnknownFaultError, InputError)
    with pytest.raises(InputError, match="'cosmic-ray'"):
        run_grid(["urban"], ["straight-line"], [0], tmp_path / "ev", faults=["none", "cosmic-ray"], progress=False)
    assert not (tmp_path / "ev" / "runs.jsonl").exists()  # refused before any run
    with pytest.raises(InputError, match="'bogus'"):
        FaultSchedule("bogus", 0)


def test_parse_faults_puts_the_baseline_first_and_dedups():
    assert parse_faults(None) == ["none"]
    assert parse_faults("mpc-failure, gps-dropout,mpc-failure") == ["none", "mpc-failure", "gps-dropout"]
    assert parse_faults(list(FAULT_NAMES[::-1])) == ["none", *[f for f in FAULT_NAMES[::-1] if f != "none"]]


def test_schedules_are_seeded_frozen_and_in_the_first_half():
    cfg = FaultConfig()
    for fault, length in (("gps-dropout", 60.0), ("lidar-blackout", 1.0), ("planner-timeout", 10.0)):
        starts = []
        for seed in range(20):
            s = FaultSchedule.build(fault, seed, 100.0, cfg)
            assert s == FaultSchedule.build(fault, seed, 100.0, cfg)  # reproducible
            t0, t1 = s.window_s
            assert 10.0 - 1e-9 <= t0 <= 50.0 + 1e-9 and t1 - t0 == pytest.approx(length)
            starts.append(t0)
        assert len(set(starts)) > 10  # the seed moves the onset
    with pytest.raises(Exception):
        s.fault = "none"  # frozen


def test_rates_of_dropped_scans_and_mpc_failures():
    scans = FaultSchedule.build("dropped-scans", 3, 100.0)
    mpc = FaultSchedule.build("mpc-failure", 3, 100.0)
    drop = np.mean([scans.scan_dropped(k) for k in range(3000)])
    fail = np.mean([mpc.mpc_fails(k) for k in range(3000)])
    # binomial: 3 sigma of 3000 draws is ~0.022 at p=0.2, ~0.016 at p=0.1
    assert abs(drop - 0.2) < 0.03 and abs(fail - 0.1) < 0.02
    assert [scans.scan_dropped(k) for k in range(50)] == [scans.scan_dropped(k) for k in range(50)]
    # a schedule injects only its own fault
    assert not any(mpc.scan_dropped(k) for k in range(100)) and not any(scans.mpc_fails(k) for k in range(100))


def test_horizon_rule(urban):
    d = math.dist(urban.start.xy, urban.goal_xy)
    assert fault_horizon_s(urban) == pytest.approx(min(urban.time_limit_s, d))
    assert fault_horizon_s(urban, max_time_s=12.0) == pytest.approx(12.0)


# ------------------------------------------------------------------ sensor faults on the observations
def test_gps_absent_for_the_whole_window_and_back_after(urban):
    cfg = FaultConfig(gps_outage_s=5.0)
    pol = Recorder()
    inj = inject_faults(pol, "gps-dropout", urban, seed=0, max_time_s=14.0, config=cfg)
    rec = run_episode(urban, inj, seed=0, max_time_s=14.0, scan_every=5)
    assert rec.error is None
    t0, t1 = inj.schedule.window_s
    inside = [g for t, g, _ in pol.seen if t0 <= t < t1]
    after = [g for t, g, _ in pol.seen if t >= t1 + 1.0 or t < t0 - 1.0]
    assert len(inside) >= 45 and not any(inside)
    assert sum(after) >= 3  # 1 Hz fixes outside the window
    assert inj.stats()["gps_withheld"] >= 4


def test_lidar_blackout_and_dropped_scans(urban):
    pol = Recorder()
    inj = inject_faults(pol, "lidar-blackout", urban, seed=1, max_time_s=6.0)
    run_episode(urban, inj, seed=1, max_time_s=6.0, scan_every=1)
    t0, t1 = inj.schedule.window_s
    assert t1 - t0 == pytest.approx(1.0)
    assert not any(s for t, _, s in pol.seen if t0 <= t < t1 - 1e-9)
    assert all(s for t, _, s in pol.seen if t < t0 - 1e-9 or t >= t1)
    assert inj.stats()["scans_dropped"] == 10

    pol = Recorder()
    inj = inject_faults(pol, "dropped-scans", urban, seed=2, max_time_s=10.0)
    run_episode(urban, inj, seed=2, max_time_s=10.0, scan_every=1)
    st = inj.stats()
    got = sum(s for *_, s in pol.seen)
    assert st["scans_seen"] == len(pol.seen) == 101 and got == st["scans_seen"] - st["scans_dropped"]
    assert 0.08 <= st["scans_dropped"] / st["scans_seen"] <= 0.35  # 20 % of 101 scans


# ------------------------------------------------------------------ control and planning faults
def test_failing_mpc_hands_over_to_the_dwa():
    sup = SafetySupervisor()
    forced = FailingMpc(sup.mpc, lambda k: k % 2 == 0)
    sup2 = SafetySupervisor(sup.config, mpc=forced)
    path = np.column_stack([np.linspace(0, 10, 21), np.zeros(21)])
    decs = [sup2.step((0.0, 0.0, 0.0), path, current_command=(0.5, 0.0)) for _ in range(4)]
    assert [d.source for d in decs] == ["dwa", "mpc", "dwa", "mpc"]
    assert decs[0].reason == "mpc_failed" and decs[0].command[0] > 0  # the DWA still drives
    assert forced.n_forced == 2 and sup2.n_takeovers == {"mpc_failed": 2}
    assert forced.config is sup.mpc.config  # everything else is the wrapped controller's


def test_mpc_failure_in_closed_loop_counts_dwa_takeovers(tmp_path):
    row = run_one(EvalJob("urban", "shortest", 0, "mpc-failure"), None, max_time_s=6.0)
    assert row["status"] == "ok" and row["fault"] == "mpc-failure" and row["key"] == "urban|shortest|0|mpc-failure"
    fs = row["fault_stats"]
    assert fs["hooks"] and fs["mpc_calls"] > 20 and fs["mpc_forced_failures"] >= 1
    assert fs["supervisor_takeovers"].get("mpc_failed") == fs["mpc_forced_failures"]
    assert not row["collided"]


def _drive(nav, sim, n, scans=True):
    step, acts = sim.last, []
    for _ in range(n):
        a = nav.act(Observation(step.t_s, step.odom, step.gps, sim.scan() if scans else None, step.detections_xy))
        acts.append(a)
        step = sim.step(a.v_mps, a.omega_radps)
    return acts


def test_planner_over_budget_stops_without_a_path_keeps_the_old_one_and_recovers(urban):
    sim = Simulator(urban, seed=3)
    nav = Navigator(planner="shortest", replan_period_s=0.5, path_stale_s=1.0)
    nav.reset(MissionContext.from_scenario(urban, sim.config.dt_s, 3))
    late = {"on": True}
    nav.install_fault_hooks(planner_over_budget=lambda t: late["on"])
    acts = _drive(nav, sim, 10)
    assert all(a.v_mps == 0.0 for a in acts) and len(nav.path) == 0 and nav.n_planner_timeouts == 10
    assert nav.n_errors == 0
    late["on"] = False
    _drive(nav, sim, 20)
    assert sim.v > 0.3 and len(nav.path) >= 2  # recovered
    old = nav.path.copy()
    late["on"] = True
    acts = _drive(nav, sim, 25)
    assert np.array_equal(nav.path, old)  # kept tracking the previous path
    assert max(a.v_mps for a in acts[-10:]) <= nav.config.watchdog.degraded_speed_mps + 1e-9  # stale path: slowed
    assert nav.n_degraded > 0 and nav.n_errors == 0


def test_a_real_planner_budget_discards_late_plans(urban):
    sim = Simulator(urban, seed=5)
    nav = Navigator(planner="shortest", planner_budget_ms=1e-6)  # every real plan is late
    nav.reset(MissionContext.from_scenario(urban, sim.config.dt_s, 5))
    acts = _drive(nav, sim, 4)
    assert all(a.v_mps == 0.0 and a.plan is None for a in acts) and nav.n_planner_timeouts == 4
    with pytest.raises(ConfigError, match="planner_budget_ms"):
        Navigator(planner="shortest", planner_budget_ms=0.0)


def test_no_scans_means_no_driving_and_a_blackout_slows_then_recovers(urban):
    sim = Simulator(urban, seed=4)
    nav = Navigator(planner="shortest")
    nav.reset(MissionContext.from_scenario(urban, sim.config.dt_s, 4))
    acts = _drive(nav, sim, 15, scans=False)  # never a scan: never drive blind on an empty map
    assert all(a.v_mps == 0.0 for a in acts) and sim.pose == urban.start
    _drive(nav, sim, 30)
    assert sim.v > 0.5
    acts = _drive(nav, sim, 12, scans=False)  # 1.2 s blackout: slowed after 0.5 s, not stopped
    assert max(a.v_mps for a in acts[-5:]) <= nav.config.watchdog.degraded_speed_mps + 1e-9
    assert min(a.v_mps for a in acts[-5:]) > 0.0
    _drive(nav, sim, 20)
    assert sim.v > nav.config.watchdog.degraded_speed_mps + 0.1 and not sim.collided  # recovered


class HoldStill:
    """A supervisor that commands standing still."""

    def step(self, *args, **kwargs):
        return SimpleNamespace(command=(0.0, 0.0), source="dwa")


def test_held_still_too_long_the_fused_map_is_cleared_and_rebuilt(urban):
    sim = Simulator(urban, seed=6)
    nav = Navigator(planner="shortest", stuck_clear_s=2.0)
    nav.reset(MissionContext.from_scenario(urban, sim.config.dt_s, 6))
    _drive(nav, sim, 10)
    old, grid = nav.fused, nav.fused.grid
    assert old.n_scans >= 5
    supervisor = nav.supervisor
    nav.supervisor = HoldStill()  # e.g. a phantom obstacle holds the robot
    _drive(nav, sim, 19)
    assert nav.n_map_clears == 0 and nav.fused is old
    _drive(nav, sim, 3)
    assert nav.n_map_clears == 1 and nav.fused is not old and nav.fused.grid.same_as(grid)
    _drive(nav, sim, 4)
    assert 2 <= nav.fused.n_scans <= 3  # rebuilt from the scans since (every 2nd cycle)
    nav.supervisor = supervisor
    _drive(nav, sim, 20)
    assert sim.v > 0.3 and nav.n_map_clears == 1


def test_hooks_do_not_touch_a_shared_supervisor(urban):
    nav = Navigator(planner="shortest")
    nav.reset(MissionContext.from_scenario(urban, 0.1, 0))
    before = nav.supervisor
    nav.install_fault_hooks(mpc_wrapper=lambda m: FailingMpc(m, lambda k: True))
    assert nav.supervisor is not before and not isinstance(before.mpc, FailingMpc)
    inj = FaultInjector(StraightLinePolicy(), FaultSchedule.build("mpc-failure", 0, 10.0))
    inj.reset(MissionContext.from_scenario(urban, 0.1, 0))
    assert inj.stats()["hooks"] is False  # a policy without hooks: nothing to install


# ------------------------------------------------------------------ the grid axis
def test_fault_axis_rows_keys_resume_and_table(tmp_path):
    out = tmp_path / "ev"
    kw = dict(max_time_s=3.0, progress=False, write_logs=True)
    rows = run_grid(["urban"], ["straight-line"], [0], out, faults=["none", "dropped-scans"], **kw)
    keys = sorted(r["key"] for r in rows)
    assert keys == ["urban|straight-line|0", "urban|straight-line|0|dropped-scans"]
    by = {r["fault"]: r for r in rows}
    assert by["dropped-scans"]["fault_stats"]["scans_dropped"] > 0 and "fault_stats" not in by["none"]
    assert by["dropped-scans"]["log"].endswith("urban/straight-line/dropped-scans/seed0.npz")
    again = run_grid(["urban"], ["straight-line"], [0, 1], out, faults=["none", "dropped-scans"], **kw)
    assert len(again) == 4 and len({r["key"] for r in again}) == 4  # resumed, nothing duplicated
    summ = summarize(again)
    assert summ["urban"]["straight-line"]["runs"] == 2  # the paper table holds the baseline only
    faults = summarize_faults(again)
    assert set(faults["urban"]["straight-line"]) == {"none", "dropped-scans"}
    table = markdown_table(summ, faults)
    assert "Success per fault" in table and "dropped-scans" in table
    assert summarize_faults([r for r in again if r["fault"] == "none"]) == {}
    # rows from before faults existed count as baseline runs
    old = [{k: v for k, v in r.items() if k != "fault"} for r in again if r["fault"] == "none"]
    assert summarize(old) == summarize([r for r in again if r["fault"] == "none"])


# ------------------------------------------------------------------ the command line
def _encomp(*args):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "encomp", *args], capture_output=True, text=True, timeout=300)


def test_cli_faults_table_and_unknown_name(tmp_path):
    r = _encomp("eval", "--scenarios", "urban", "--planners", "straight-line", "--seeds", "1", "--out",
                str(tmp_path / "bad"), "--faults", "gps-dropout,cosmic-ray")
    assert r.returncode != 0 and "cosmic-ray" in r.stderr
    out = tmp_path / "ev"
    r = _encomp("eval", "--scenarios", "urban", "--planners", "straight-line", "--seeds", "1", "--out", str(out),
                "--faults", "lidar-blackout", "--max-time", "2", "--no-plots")
    assert r.returncode == 0, r.stderr
    table = (out / "table.md").read_text()
    assert "Success per fault" in table and "| Planner | none | lidar-blackout |" in table
    import json

    by = json.loads((out / "faults.json").read_text())["urban"]["straight-line"]
    assert set(by) == {"none", "lidar-blackout"} and by["lidar-blackout"]["runs"] == 1


def test_perception_stays_in_phase_after_cycles_at_the_goal(urban):
    """Cycles spent at the goal are early returns; scans every 2nd cycle must still be fused after."""
    sim = Simulator(urban, seed=7)
    nav = Navigator(planner="shortest")
    nav.reset(MissionContext.from_scenario(urban, sim.config.dt_s, 7))
    step = sim.last
    for k in range(12):
        if k == 5:  # the estimate comes within tolerance of the goal for one cycle
            nav.goal = nav.est.xy.copy()
        if k == 6:
            nav.goal = np.asarray(urban.goal_xy, float)
        nav.act(Observation(step.t_s, step.odom, step.gps, sim.scan() if k % 2 == 0 else None, step.detections_xy))
        step = sim.step(0.0, 0.0)
    assert nav.fused.n_scans == 6 and nav.n_watchdog_stops == 0
