import numpy as np
import pytest

from encomp.errors import InputError
from encomp.localization import ate_rmse, load_plaza, plaza_path, read_tum, write_tum
from encomp.localization.datasets import localize_plaza


def test_tum_round_trip(tmp_path):
    t = np.array([0.0, 0.1, 0.25])
    poses = np.array([[0.0, 0.0, 0.0], [1.0, -2.0, 3.0], [5.5, 4.25, -3.1]])
    p = tmp_path / "traj.tum"
    write_tum(p, t, poses)
    t2, p2 = read_tum(p)
    np.testing.assert_allclose(t2, t)
    np.testing.assert_allclose(p2[:, :2], poses[:, :2])
    np.testing.assert_allclose(np.angle(np.exp(1j * (p2[:, 2] - poses[:, 2]))), 0.0, atol=1e-8)
    line = p.read_text().splitlines()[1].split()
    assert len(line) == 8


def test_tum_bad_input(tmp_path):
    with pytest.raises(InputError, match="strictly increasing"):
        write_tum(tmp_path / "x.tum", [0.0, 0.0], np.zeros((2, 3)))
    (tmp_path / "bad.tum").write_text("0 1 2 3\n")
    with pytest.raises(InputError, match="8 numbers"):
        read_tum(tmp_path / "bad.tum")


def test_ate_hand_checked():
    ref = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    est = ref + np.array([[0.0, 1.0], [0.0, 1.0], [0.0, 1.0]])
    assert ate_rmse(est, ref).rmse_m == pytest.approx(1.0)
    assert ate_rmse(est, ref, align=True).rmse_m == pytest.approx(0.0, abs=1e-12)
    c, s = np.cos(0.3), np.sin(0.3)
    rot = ref @ np.array([[c, s], [-s, c]]) + [4.0, -2.0]
    assert ate_rmse(rot, ref, align=True).rmse_m == pytest.approx(0.0, abs=1e-9)


def test_ate_matches_evo(tmp_path):
    evo_core = pytest.importorskip("evo.core", reason="evo (validate extra) not installed")
    from evo.core import metrics, sync
    from evo.tools import file_interface

    rng = np.random.default_rng(0)
    t = np.arange(50) * 0.1
    ref = np.column_stack([t, np.sin(t), 0.1 * t])
    est = ref + np.column_stack([rng.normal(0, 0.3, (50, 2)), np.zeros(50)])
    write_tum(tmp_path / "ref.tum", t, ref)
    write_tum(tmp_path / "est.tum", t, est)
    tr = file_interface.read_tum_trajectory_file(str(tmp_path / "ref.tum"))
    te = file_interface.read_tum_trajectory_file(str(tmp_path / "est.tum"))
    tr, te = sync.associate_trajectories(tr, te)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((tr, te))
    assert ate_rmse(est, ref).rmse_m == pytest.approx(ape.get_statistic(metrics.StatisticsType.rmse), rel=1e-9)


@pytest.mark.skipif(plaza_path("Plaza1") is None, reason="gtsam/Data/Plaza1_.mat not in the installed gtsam")
def test_plaza1_ranges_beat_dead_reckoning():
    """Real robot data, first 1000 odometry steps (~200 s; the full-log figure is in the issue report)."""
    d = load_plaza(plaza_path("Plaza1"))
    run = localize_plaza(d, max_steps=1000)
    ate = ate_rmse(run.online, run.truth).rmse_m
    dr = ate_rmse(d.dead_reckoning[:1001, 1:3], d.truth[:1001, 1:3]).rmse_m  # 0.92 m
    assert run.n_ranges > 300
    assert ate <= 1.0
    assert ate < 0.6 * dr
