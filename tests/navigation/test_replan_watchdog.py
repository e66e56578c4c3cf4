"""ReplanPolicy (when to plan, which path to keep) and Watchdog (degrade, stop, clear)."""
import numpy as np
import pytest

from encomp.errors import ConfigError
from encomp.grid import GridSpec
from encomp.maps import MultiMap
from encomp.navigation import ReplanConfig, ReplanPolicy, Watchdog, WatchdogConfig
from planners.registry import path_costs


def test_stuck_fires_once_per_window_and_resets_on_progress():
    rp = ReplanPolicy()
    rp.reset((0.0, 0.0))
    fired = [rp.stuck(0.1 * k, (0.0, 0.0)) for k in range(0, 61)]  # 6 s standing still
    assert fired.count(True) == 1 and fired.index(True) == 50  # after 5.0 s, then the window restarts
    assert not rp.stuck(6.2, (1.0, 0.0)) and not rp.stuck(11.0, (1.0, 0.0))  # progress re-anchors
    assert rp.stuck(11.3, (1.0, 0.0)) and rp.n_stuck == 2


def test_replan_is_due_by_period_without_a_path_or_when_stuck():
    rp = ReplanPolicy(ReplanConfig(replan_period_s=1.0))
    rp.reset((0.0, 0.0))
    assert rp.due(0.0, has_path=True)  # never planned
    rp.planned(0.0)
    assert not rp.due(0.5, has_path=True) and rp.due(0.5, has_path=False) and rp.due(0.5, True, stuck=True)
    assert rp.due(1.0, has_path=True)
    with pytest.raises(ConfigError, match="replan_period_s"):
        ReplanConfig(replan_period_s=0.0)


def test_hysteresis_keeps_an_equal_path_and_drops_a_shorter_or_blocked_one():
    g = GridSpec(0.0, 0.0, 0.5, (40, 40))
    trav = np.ones(g.shape)
    maps = MultiMap(g, {"traversable": trav, "phi": np.zeros(g.shape)})
    path = np.array([[1.0, 1.0], [10.0, 1.0], [10.0, 10.0]])
    same_cost = np.array([[1.0, 1.0], [1.0, 10.0], [10.0, 10.0]])

    def cost_on(m):
        return lambda paths: [c.cost for c in path_costs(m, paths)]

    assert ReplanPolicy.keep_current(path, (1.0, 1.0), same_cost, cost_on(maps))  # equal: no dithering
    shorter = np.array([[1.0, 1.0], [10.0, 10.0]])  # 12.7 m vs 18 m
    assert not ReplanPolicy.keep_current(path, (1.0, 1.0), shorter, cost_on(maps))
    trav2 = trav.copy()
    trav2[g.world_to_cell(np.array([[10.0, 5.0]]))[0][0], :] = 0.0  # a wall across the current path
    blocked = MultiMap(g, {"traversable": trav2, "phi": np.zeros(g.shape)})
    assert not ReplanPolicy.keep_current(path, (1.0, 1.0), same_cost, cost_on(blocked))
    assert not ReplanPolicy.keep_current(path, (1.0, 5.0), same_cost, cost_on(maps))  # 4 m off the path


def test_watchdog_degrades_on_stale_inputs_stops_when_blind_and_clears_when_stuck():
    cfg = WatchdogConfig(scan_timeout_s=0.5, scan_stop_s=3.0, path_stale_s=3.0, degraded_speed_mps=0.5,
                         stuck_clear_s=2.0)
    wd = Watchdog(cfg)
    wd.reset(min_scan_timeout_s=0.4)
    cmd, mode, clear = wd.filter((1.0, 0.2), "mpc", 10.0, last_scan_t=9.9, path_t=9.0, has_path=True)
    assert (cmd, mode, clear) == ((1.0, 0.2), "mpc", False)  # fresh: unchanged
    cmd, mode, _ = wd.filter((1.0, 0.2), "mpc", 10.0, last_scan_t=9.0, path_t=9.0, has_path=True)
    assert cmd == pytest.approx((0.5, 0.1)) and mode == "mpc" and wd.n_degraded == 1  # same curvature
    cmd, _, _ = wd.filter((1.0, 0.2), "mpc", 13.5, last_scan_t=13.4, path_t=10.0, has_path=True)
    assert cmd == pytest.approx((0.5, 0.1))  # the path went stale
    cmd, mode, _ = wd.filter((1.0, 0.2), "mpc", 20.0, last_scan_t=16.0, path_t=20.0, has_path=True)
    assert (cmd, mode) == ((0.0, 0.0), "stop") and wd.n_stops == 1  # blind for 4 s
    clears = [wd.filter((0.0, 0.0), "mpc", 20.0 + 0.1 * k, 20.0 + 0.1 * k, 20.0, True)[2] for k in range(1, 45)]
    # standing since the stop at 20.0 s: a clear at 22.0 s (k = 20, index 19), then every 2 s
    assert clears.count(True) == 2 and clears.index(True) == 19 and wd.n_clears == 2
    with pytest.raises(ConfigError, match="scan_stop_s"):
        WatchdogConfig(scan_stop_s=-1.0)
