"""``encomp loc-eval --scenarios``: the route drive, the Navigator's localization on it, ICP errors,
the scan-factor kernel."""
import math

import numpy as np
import pytest

from encomp.evaluation.loc_scenarios import (LocVariant, _masked, drive_commands, icp_errors, out_and_back_route,
                                         run_figures, scenario_drive)
from encomp.cli import main
from encomp.errors import ConfigError
from encomp.localization import Localizer, LocalizerConfig


@pytest.mark.parametrize("name", ["urban", "forest", "mixed"])
def test_route_is_out_and_back_and_the_drive_collision_free(name):
    """Start -> reference route -> goal -> back to the start, >= 200 m, and the pure-pursuit drive of it never
    comes within the robot radius of a solid (the simulator would also have raised on a collision)."""
    pytest.importorskip("open3d")
    from encomp.sim import load_scenario
    from encomp.sim.simulator import Simulator

    sc = load_scenario(name)
    r = out_and_back_route(sc)
    assert np.allclose(r[0], sc.start.xy) and np.allclose(r[-1], sc.start.xy)
    assert np.min(np.hypot(*(r - np.asarray(sc.goal_xy)).T)) < 1e-9
    assert np.sum(np.hypot(*np.diff(r, axis=0).T)) >= 200.0
    cmds = drive_commands(sc)
    sim = Simulator(sc, seed=0)
    xy = [sim.pose.xy]
    for v, w in cmds:
        st = sim.step(v, w)
        assert not st.collided
        xy.append(st.pose.xy)
    xy = np.array(xy)
    assert np.sum(np.hypot(*np.diff(xy, axis=0).T)) >= 200.0
    assert np.hypot(*(xy[-1] - sc.start.xy)) < 0.5                       # back at the start
    assert np.min(np.hypot(*(xy - np.asarray(sc.goal_xy)).T)) < 1.0       # went to the goal
    assert sim.world.clearance(xy).min() > sim.config.robot.radius_m


def test_masked_observation_drops_gps_only_inside_the_outage():
    from encomp.types import Observation
    from encomp.geometry import Pose2
    from encomp.types import GpsFix, OdomReading

    odom = OdomReading(1.0, 0.0, Pose2(0, 0, 0), Pose2(0.1, 0, 0))
    fix = GpsFix(True, np.array([1.0, 2.0]), 2.0)
    for t, dropped in ((79.9, False), (80.0, True), (139.9, True), (140.0, False)):
        o = _masked(Observation(t, odom, fix, None, np.zeros((0, 2))), (80.0, 140.0))
        assert o.gps.available is not dropped
        assert o.odom is odom and o.t_s == t
        if dropped:
            assert np.isnan(o.gps.xy_m).all() and o.gps.sigma_m == 2.0


def test_short_drive_runs_the_navigators_scan_matching_unchanged():
    """30 s of forest: the scan variant's PoseTracker adds one ICP factor per 1 s keyframe (relative yaw within 0.1 deg
    of the truth in median), the GPS + odometry variant none; the probes do not change the estimate (a bare
    PoseTracker fed the same observations gives the same poses); the dropout twin differs only from the outage on."""
    pytest.importorskip("open3d")
    from encomp.localization import PoseTracker
    from encomp.types import Observation
    from encomp.sim import load_scenario
    from encomp.sim.simulator import Simulator

    outage = (10.0, 20.0)
    d = scenario_drive("forest", 3, (LocVariant("scan"), LocVariant("odom_gps", scan_match=False)), outage_s=outage,
                       max_steps=300)
    scan, plain = d.runs[("scan", False)], d.runs[("odom_gps", False)]
    rel = np.array(scan.probe.relative)
    assert len(rel) >= 25 and not plain.probe.relative
    assert np.all(rel[:, 1] - rel[:, 0] == 10)
    yaw_true = d.truth[rel[:, 1].astype(int), 2] - d.truth[rel[:, 0].astype(int), 2]
    yaw_err_deg = np.degrees(np.abs(np.remainder(rel[:, 4] - yaw_true + math.pi, 2 * math.pi) - math.pi))
    assert np.median(yaw_err_deg) < 0.1 and yaw_err_deg.max() < 0.5   # forest, 10 seeds: p95 0.17 deg
    t = d.t_s
    on, on2 = np.array(scan.online), np.array(d.runs[("scan", True)].online)
    first_fix_in_outage = np.nonzero(t >= outage[0])[0][0]
    assert np.array_equal(on[:first_fix_in_outage], on2[:first_fix_in_outage])
    assert not np.allclose(on[t >= outage[1]], on2[t >= outage[1]])
    # a bare PoseTracker on the same observations (same seed, same scan schedule): bitwise the same estimates
    sc = load_scenario("forest")
    from encomp.evaluation.loc_scenarios import SCAN_EVERY, _cached_commands

    sim = Simulator(sc, seed=3)
    nav = PoseTracker(LocVariant("scan").pose_config())
    nav.reset(sc.start, sim.config.dt_s)
    step, bare = sim.last, []
    cmds = _cached_commands(sc)[:60]
    for k in range(len(cmds) + 1):
        s = sim.scan() if k % SCAN_EVERY == 0 else None
        nav.update(Observation(step.t_s, step.odom, step.gps, s, step.detections_xy))
        bare.append(nav.estimate.as_array())
        if k < len(cmds):
            step = sim.step(*cmds[k])
    # the lockstep run drew the same simulator samples: the first 60 cycles match bit for bit
    assert np.array_equal(np.array(bare), on[:61])
    f = run_figures(d, "scan", outage_s=outage)
    assert f["n_scan_factors"] == len(rel) and f["icp_n"] == len(rel)
    assert 0 < f["ate_online_m"] < 2.0 and f["dropout_peak_m"] >= f["error_before_m"] * 0.5


def test_icp_errors_against_hand_made_truth():
    truth = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, math.pi / 2], [1.0, 2.0, math.pi / 2]])
    # pose 1 in pose 0: (1, 0, 0); pose 3 in pose 2 (facing +y): (1, 0, 0)
    rel = np.array([[0, 1, 1.1, 0.0, 0.0], [2, 3, 1.1, 0.0, math.radians(2.0)]])
    e = icp_errors(truth, rel)
    assert e["icp_n"] == 2
    assert e["icp_rms_x_m"] == pytest.approx(0.1)
    assert e["icp_rms_y_m"] == pytest.approx(0.0, abs=1e-12)
    assert e["icp_rms_yaw_deg"] == pytest.approx(math.sqrt(2.0))
    assert e["icp_scale_err"] == pytest.approx(0.1)
    assert icp_errors(truth, np.zeros((0, 5))) == {"icp_n": 0.0}


def _pulled_x(kernel):
    loc = Localizer(LocalizerConfig(relative_kernel=kernel, estimate_odom_calibration=False))
    loc.initialize(0.0, (0.0, 0.0, 0.0), sigmas=(1e-3, 1e-3, 1e-3))
    loc.add_odometry(0.1, (1.0, 0.0, 0.0), sigmas=(0.05, 0.05, 0.01))
    loc.add_relative_pose(0, 1, (3.0, 0.0, 0.0), (0.05, 0.05, 0.001))  # a wrong match, 2 m = 40 sigma off
    return loc.update().pose.x_m


def test_relative_kernel_downweights_a_wrong_scan_match_and_none_is_the_default():
    plain = _pulled_x("none")
    assert plain == pytest.approx(2.0, abs=0.05)                      # Gaussian: halfway, equal sigmas
    assert abs(_pulled_x("huber") - 1.0) < 0.5 * abs(plain - 1.0)     # Huber: mostly odometry
    assert LocalizerConfig().relative_kernel == "none"
    with pytest.raises(ConfigError, match="relative_kernel"):
        LocalizerConfig(relative_kernel="l2")
    with pytest.raises(ConfigError, match="relative_kernel_k"):
        LocalizerConfig(relative_kernel_k=0.0)


def test_variant_configs():
    from encomp.navigator import NavigatorConfig

    base = NavigatorConfig().pose
    assert LocVariant("scan").pose_config() == base                 # the system as it runs
    assert LocVariant("o", scan_match=False).pose_config().scan_match_period_s == 0.0
    c = LocVariant("t", sigmas=(0.05, 0.05, 0.001), kernel="huber", kernel_k=2.0).pose_config()
    assert c.scan_match_sigmas == (0.05, 0.05, 0.001)
    assert (c.localization.relative_kernel, c.localization.relative_kernel_k) == ("huber", 2.0)


def test_loc_eval_scenarios_bad_arguments(capsys):
    assert main(["loc-eval", "--scenarios", " , ", "--no-gps", "--no-plaza"]) == 2
    assert "--scenarios" in capsys.readouterr().err
    assert main(["loc-eval", "--scenarios", "atlantis", "--no-gps", "--no-plaza"]) == 2
    assert "atlantis" in capsys.readouterr().err
    assert main(["loc-eval", "--scan-variants", "--no-gps", "--no-plaza"]) == 2
    assert "--scan-variants" in capsys.readouterr().err
    assert main(["loc-eval", "--scenarios", "urban", "--variants", "scan,nope", "--no-gps", "--no-plaza"]) == 2
    assert "nope" in capsys.readouterr().err
