"""Files the library writes (atomically) get the mode any new file gets under the umask,
not a temporary file's 0600 nor a fixed 0644."""
import os
import stat

import numpy as np
import pytest


@pytest.fixture(params=[0o022, 0o027, 0o002])
def umask(request):
    old = os.umask(request.param)
    try:
        yield request.param
    finally:
        os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_encomp_maps_outputs_have_the_umask_mode(tmp_path, umask):
    from encomp.cli.maps import run_maps
    from encomp.perception.synthetic import lattice_box, lattice_ground

    pts = np.concatenate([lattice_ground(-5, 5, -5, 5, 0.2, exclude=[(0, 1, 0, 1)]),
                          lattice_box(0.02, 0.98, 0.02, 0.98, 0.0, 1.0, 0.1)])
    cloud = tmp_path / "c.ply"
    import open3d as o3d

    assert o3d.io.write_point_cloud(str(cloud), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)))
    out = tmp_path / "out"
    run_maps(str(cloud), str(out), goal=(4.0, 4.0))
    assert _mode(out / "maps.npz") == 0o666 & ~umask
    assert _mode(out / "cover.png") == 0o666 & ~umask
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []  # no temporary file left


def test_tum_trajectory_has_the_umask_mode(tmp_path, umask):
    from encomp.localization import write_tum

    write_tum(tmp_path / "t.tum", [0.0, 1.0], np.zeros((2, 3)))
    assert _mode(tmp_path / "t.tum") == 0o666 & ~umask


def test_scenario_file_and_run_log_have_the_umask_mode(tmp_path, umask):
    from encomp.evaluation.log import save_run_log
    from encomp.evaluation.policies import StraightLinePolicy
    from encomp.evaluation.runner import run_episode
    from encomp.sim import load_scenario, save_scenario

    scn = load_scenario("urban")
    save_scenario(scn, tmp_path / "s.toml")
    assert _mode(tmp_path / "s.toml") == 0o666 & ~umask
    rec = run_episode(scn, StraightLinePolicy(), 0, max_time_s=0.3, scan_every=10**9)
    save_run_log(rec, tmp_path / "run.npz")
    assert _mode(tmp_path / "run.npz") == 0o666 & ~umask
