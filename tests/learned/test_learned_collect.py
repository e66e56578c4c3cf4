"""Exploration logs from the simulator: format, skip-existing resume, and build from raw logs."""
import h5py
import numpy as np
import pytest

from encomp.evaluation.collect import CollectConfig, collect, raw_log_sources
from encomp.errors import ConfigError, InputError
from learned.dataset import BuildConfig, build_dataset

from learned.spec import ObservationSpec

TINY_SPEC = ObservationSpec(crop_cells=16, crop_resolution_m=1.0)

CFG = CollectConfig(duration_s=12.0, size_m=40.0, kinds=("urban",), scan_period_s=1.0)


@pytest.fixture(scope="module")
def raw_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("raw")
    res = collect(d, 1, seed=5, cfg=CFG, workers=1, progress=False)
    assert res.written == 1 and res.skipped == 0
    return d


def test_raw_log_contents(raw_dir):
    with h5py.File(raw_dir / "world-00000.h5") as f:
        assert f.attrs["format"] == "encomp-raw-log"
        T = len(f["odom/t_s"])
        assert T == 121 and f["odom/pose"].shape == (T, 3) and f["cmd"].shape == (T, 2)
        assert len(f["scans/step"]) == 13 and f["scans/offsets"][-1] == len(f["scans/points"])
        assert f["threats/xy"].shape[:2][0] == T
        assert f.attrs["format_version"] == 2
        assert f["scans/origin_world"].shape == (13, 3) and len(f["detections/offsets"]) == T + 1
        assert f["detections/offsets"][-1] == len(f["detections/xy"])
        assert np.all(f["cmd"][:, 0] >= 0) and np.all(f["cmd"][:, 0] <= 2.0)
    assert not list(raw_dir.glob(".*tmp*"))  # no temporary files left behind


def test_existing_worlds_are_skipped(raw_dir):
    before = (raw_dir / "world-00000.h5").stat().st_mtime_ns
    res = collect(raw_dir, 1, seed=5, cfg=CFG, workers=1, progress=False)
    assert res.written == 0 and res.skipped == 1
    assert (raw_dir / "world-00000.h5").stat().st_mtime_ns == before


def test_build_from_raw_logs(raw_dir):
    src = raw_log_sources(raw_dir)
    log = src[0]()
    assert log.poses.shape == (13, 3)
    assert log.action_poses.shape == (13, 3)  # odometry: actions come from its relative motion
    mm = log.maps_at(3)
    # the Navigator's layers: perception (height, cover, shelter, traversable, ground) + ATAVE (belief, tau, phi)
    assert {"height", "cover", "shelter", "traversable", "ground", "belief", "tau", "phi",
            "traversable_scan"} <= set(mm.layers)
    cfg = BuildConfig(obs_spec=TINY_SPEC, goal_min_m=2.0, goal_max_m=10.0, segments_per_log=3)
    ds = build_dataset([log], cfg, np.random.default_rng(0))
    assert len(ds) > 0 and np.all(np.isfinite(ds.reward))


def test_bad_collect_inputs(tmp_path):
    with pytest.raises(ConfigError, match="kinds"):
        CollectConfig(kinds=("moon",))
    with pytest.raises(InputError, match="n_worlds"):
        collect(tmp_path, 0)
    with pytest.raises(InputError, match="no raw logs"):
        raw_log_sources(tmp_path)


def test_maps_equal_the_navigators(raw_dir):
    """The dataset's maps are the Navigator's: a logged run replayed through the data-collection
    path (LogReplay) and through a Navigator fed the same observations gives identical planning
    maps at every replan."""
    from encomp.evaluation.collect import LogReplay, RawLog
    from encomp.navigator import Navigator

    log = RawLog.read(raw_dir / "world-00000.h5")
    replay = LogReplay(log)
    nav = Navigator(replay.config, use_critic=False)
    nav.reset(replay.context)
    plans = {}
    for i in range(min(len(log.t_s), 45)):
        act = nav.act(replay.observation(i))
        if act.mode == "replan":
            plans[i] = nav.maps
    assert len(plans) >= 3
    collected = LogReplay(log)
    for i, maps in plans.items():
        got = collected.maps_at(i)
        assert set(maps) <= set(got)
        for name in maps:
            np.testing.assert_array_equal(np.asarray(got[name]), np.asarray(maps[name]), err_msg=f"cycle {i}: {name}")
    assert np.nanmax(got["height"]) > np.nanmin(got["height"])  # the scans were fused


def test_old_raw_log_format_is_refused(raw_dir, tmp_path):
    import shutil

    p = tmp_path / "world-00000.h5"
    shutil.copy(raw_dir / "world-00000.h5", p)
    with h5py.File(p, "r+") as f:
        f.attrs["format_version"] = 1
    with pytest.raises(InputError, match="format_version 1"):
        raw_log_sources(tmp_path)[0]()
