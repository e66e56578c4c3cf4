"""Dataset build and HDF5 round trip; bad datasets raise typed errors naming file and field."""
import h5py
import numpy as np
import pytest

from learned.dataset import BuildConfig, DatasetError, LogSource, build_dataset, load_dataset, write_dataset
from encomp.errors import ConfigError, InputError
from learned.synthetic import synthetic_world
from learned.spec import ObservationSpec

TINY_SPEC = ObservationSpec(crop_cells=16, crop_resolution_m=1.0)


def test_round_trip_and_goal_relabelling(tiny_dataset):
    ds = load_dataset(tiny_dataset)
    assert len(ds) > 0 and ds.maps.dtype == np.float16
    d_goal = np.hypot(*ds.goal_r.T)
    # relabelled goals: the segment start is 10-30 m from its goal
    starts = np.r_[True, ds.segment[1:] != ds.segment[:-1]]
    assert np.all((d_goal[starts] >= 10.0 - 1e-4) & (d_goal[starts] <= 30.0 + 1e-4))
    # exactly one done per segment, at its end
    ends = np.r_[ds.segment[1:] != ds.segment[:-1], True]
    assert np.array_equal(ds.done.astype(bool), ends)
    assert np.allclose(ds.reward, ds.reward_terms.sum(1), atol=1e-5)
    # next_goal_r of one step is goal_r of the next within a segment
    same = ~ends
    assert np.allclose(ds.next_goal_r[:-1][same[:-1]], ds.goal_r[1:][same[:-1]], atol=1e-4)


def test_actions_within_robot_limits(tiny_dataset):
    ds = load_dataset(tiny_dataset)
    assert ds.action[:, 0].min() >= -1e-6 and ds.action[:, 0].max() <= 2.0 + 1e-3
    assert np.abs(ds.action[:, 1]).max() <= 1.5 + 1e-3


def test_empty_and_nan_datasets_are_refused(tmp_path):
    world = synthetic_world(np.random.default_rng(0), size_m=30.0)
    still = LogSource(np.tile([[15.0, 15.0, 0.0]], (20, 1)), lambda t: world, "still")  # never 10 m away
    ds = build_dataset([still], BuildConfig(obs_spec=TINY_SPEC), np.random.default_rng(0))
    with pytest.raises(DatasetError, match="empty"):
        write_dataset(ds, tmp_path / "e.h5")
    assert not (tmp_path / "e.h5").exists()


def test_corrupted_fields_name_file_and_field(tiny_dataset, tmp_path):
    import shutil

    p = tmp_path / "nan.h5"
    shutil.copy(tiny_dataset, p)
    with h5py.File(p, "r+") as f:
        r = f["transitions/reward"]
        r[3] = np.nan
    with pytest.raises(DatasetError, match=r"nan\.h5.*'reward'"):
        load_dataset(p)
    p2 = tmp_path / "nanmap.h5"
    shutil.copy(tiny_dataset, p2)
    with h5py.File(p2, "r+") as f:
        m = f["frames/maps"]
        m[0, 0, 0, 0] = np.nan
    with pytest.raises(DatasetError, match="'maps'"):
        load_dataset(p2)
    p3 = tmp_path / "trunc.h5"
    p3.write_bytes(tiny_dataset.read_bytes()[:1000])
    with pytest.raises(DatasetError, match="trunc.h5"):
        load_dataset(p3)
    with pytest.raises(DatasetError, match="no such"):
        load_dataset(tmp_path / "none.h5")


def test_bad_build_inputs():
    with pytest.raises(ConfigError, match="goal_max_m"):
        BuildConfig(goal_min_m=20.0, goal_max_m=10.0)
    world = synthetic_world(np.random.default_rng(0), size_m=30.0)
    bad = LogSource(np.full((5, 3), np.nan), lambda t: world, "nanlog")
    with pytest.raises(InputError, match="nanlog"):
        build_dataset([bad], BuildConfig(obs_spec=TINY_SPEC), np.random.default_rng(0))


def test_merge_offsets_indices(tiny_dataset):
    from learned.dataset import merge_datasets

    ds = load_dataset(tiny_dataset)
    m = merge_datasets([ds, ds])
    assert len(m) == 2 * len(ds) and len(m.maps) == 2 * len(ds.maps)
    assert np.array_equal(m.maps[m.frame[len(ds):]], ds.maps[ds.frame])
    assert len(np.unique(m.segment)) == 2 * len(np.unique(ds.segment))
    m.validate()
