import numpy as np
import pytest

from learned.dataset import BuildConfig, build_dataset, write_dataset
from learned.spec import ObservationSpec
from learned.synthetic import synthetic_logs

TINY_SPEC = ObservationSpec(crop_cells=16, crop_resolution_m=1.0)


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """A small synthetic dataset on disk (2 worlds, short drives, 16x16 crops)."""
    cfg = BuildConfig(segments_per_log=6, obs_spec=TINY_SPEC, max_segment_steps=30)
    ds = build_dataset(synthetic_logs(2, seed=3, n_steps=80), cfg, np.random.default_rng(0))
    path = tmp_path_factory.mktemp("ds") / "tiny.h5"
    write_dataset(ds, path, source="test")
    return path
