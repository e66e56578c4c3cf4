"""`encomp maps` on other people's clouds: --resolution, --set, per-point ground labels
(points.npz, points.las) and the sparse-cloud warning, through the CLI."""
import json
import os

import numpy as np
import pytest

from encomp.cli import main
from encomp.perception.synthetic import lattice_box, lattice_ground

BOX = (0.02, 1.98, 0.02, 1.98)  # a 2 m x 2 m x 1.5 m box on a 20 m x 20 m plane


def _plane_and_box():
    return np.concatenate([lattice_ground(-10, 10, -10, 10, 0.2, exclude=[(0, 2, 0, 2)]),
                           lattice_box(*BOX, 0.0, 1.5, 0.1)])


def _airborne(step_m=17.0):
    """An airborne-like cloud: one return every 17 m over 340 m, a third of them 1-6 m up."""
    rng = np.random.default_rng(0)
    g = lattice_ground(0, 340, 0, 340, step_m)
    g[:, 2] += rng.uniform(1.0, 6.0, len(g)) * (rng.random(len(g)) < 0.3)
    return g


def _write_ply(path, pts):
    import open3d as o3d

    assert o3d.io.write_point_cloud(str(path), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)))
    return path


def _write_las(path, pts):
    import laspy

    hdr = laspy.LasHeader(point_format=3, version="1.2")
    hdr.scales = np.array([0.001, 0.001, 0.001])
    hdr.offsets = pts.min(axis=0)
    las = laspy.LasData(hdr)
    las.x, las.y, las.z = pts[:, 0], pts[:, 1], pts[:, 2]
    las.write(str(path))
    return path


def _summary(out):
    return json.loads((out / "summary.json").read_text())


def test_resolution_sets_the_grid_and_is_reported(tmp_path):
    f = _write_ply(tmp_path / "c.ply", _plane_and_box())
    for res, n in ((0.5, 40), (0.25, 80), (2.0, 10)):
        out = tmp_path / f"r{res}"
        assert main(["maps", str(f), "--out", str(out), "--resolution", str(res), "--no-png"]) == 0
        z = np.load(out / "maps.npz")
        assert tuple(z["grid_shape"]) == (n, n) and float(z["grid_resolution_m"]) == res
        assert z["layer_height"].shape == (n, n)
        s = _summary(out)
        assert s["resolution_m"] == res and s["grid"] == [n, n]


def test_bad_resolution_fails_before_reading_the_file(tmp_path, capsys, monkeypatch):
    import encomp.perception as perception

    monkeypatch.setattr(perception, "read_point_cloud", lambda p: pytest.fail("read before the options were checked"))
    for bad in ("0", "-1", "nan", "1e-9"):
        assert main(["maps", str(tmp_path / "c.ply"), "--out", str(tmp_path / "o"), "--resolution", bad]) == 2
        assert f"--resolution must be a number of m per cell" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_set_changes_a_perception_field(tmp_path):
    f = _write_ply(tmp_path / "a.ply", _airborne())
    assert main(["maps", str(f), "--out", str(tmp_path / "d"), "--no-png"]) == 0
    assert main(["maps", str(f), "--out", str(tmp_path / "s"), "--no-png", "--set", "ground.cell_m=40",
                 "--set", "ground.cone_slope_deg=25"]) == 0
    d, s = _summary(tmp_path / "d"), _summary(tmp_path / "s")
    assert s["perception_sets"] == ["ground.cell_m=40", "ground.cone_slope_deg=25"] and s["sparsity"]["cell_m"] == 40.0
    # 1 m cells: every lone return is its own ground; 40 m cells see the raised ones
    assert d["ground_points"] == d["points"] and s["ground_points"] < s["points"]
    z = np.load(tmp_path / "s" / "points.npz")
    assert not z["ground"][z["xyz"][:, 2] > 1.0].any()


@pytest.mark.parametrize("bad, named", [("cover.nope=1", "cover.nope"), ("nosuch.cell_m=1", "nosuch"),
                                        ("ground.cell_m", "ground.cell_m"), ("ground.cell_m=-1", "cell_m")])
def test_bad_set_fails_with_its_name_before_any_work(tmp_path, capsys, monkeypatch, bad, named):
    import encomp.perception as perception

    f = _write_ply(tmp_path / "c.ply", _plane_and_box())
    monkeypatch.setattr(perception, "read_point_cloud", lambda p: pytest.fail("read before --set was checked"))
    assert main(["maps", str(f), "--out", str(tmp_path / "o"), "--set", bad]) == 2
    err = capsys.readouterr().err
    assert "encomp: error:" in err and named in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("suffix", [".ply", ".las"])
def test_points_npz_has_one_right_label_per_input_point(tmp_path, suffix):
    pts = _plane_and_box()
    if suffix == ".ply":  # a PLY may hold non-finite rows: they are kept, labelled 0, not processed
        pts = np.insert(pts, [3, 100], [[np.nan, 0.0, 0.0], [1.0, np.inf, 0.0]], axis=0)
    f = (_write_ply if suffix == ".ply" else _write_las)(tmp_path / f"c{suffix}", pts)
    out = tmp_path / "o"
    assert main(["maps", str(f), "--out", str(out), "--no-png"]) == 0
    z = np.load(out / "points.npz")
    xyz, ground, cls = z["xyz"], z["ground"], z["classification"]
    assert xyz.shape == pts.shape and ground.shape == cls.shape == z["cover"].shape == z["finite"].shape == (len(pts),)
    np.testing.assert_allclose(xyz, pts, atol=1e-3)
    fin = np.all(np.isfinite(pts), axis=1)
    np.testing.assert_array_equal(z["finite"], fin)
    inside = fin & (xyz[:, 0] >= BOX[0] - 1e-6) & (xyz[:, 0] <= BOX[1] + 1e-6) & \
        (xyz[:, 1] >= BOX[2] - 1e-6) & (xyz[:, 1] <= BOX[3] + 1e-6)
    plane = fin & ~inside
    assert ground[plane].all()  # every plane point is ground
    assert not ground[inside & (xyz[:, 2] > 0.3)].any()  # no box point above 0.3 m is
    assert z["cover"][inside & (xyz[:, 2] > 0.5)].all() and not z["cover"][plane].any()
    np.testing.assert_array_equal(cls, np.where(~fin, 0, np.where(ground, 2, 1)))
    s = _summary(out)
    assert s["rows"] == len(pts) and s["points"] == fin.sum() and s["ground_points"] == ground.sum()
    # written atomically with normal permissions: no temporary file left behind
    assert sorted(os.listdir(out)) == ["maps.npz", "points.npz", "summary.json"]
    assert os.stat(out / "points.npz").st_mode & 0o777 == 0o644


def test_las_copy_carries_the_classification(tmp_path):
    import laspy

    f = _write_ply(tmp_path / "c.ply", _plane_and_box())
    out = tmp_path / "o"
    assert main(["maps", str(f), "--out", str(out), "--no-png", "--las"]) == 0
    z = np.load(out / "points.npz")
    las = laspy.read(str(out / "points.las"))
    assert len(las.points) == len(z["xyz"])
    np.testing.assert_array_equal(np.asarray(las.classification), z["classification"])
    np.testing.assert_array_equal(np.asarray(las.cover).astype(bool), z["cover"])
    np.testing.assert_allclose(np.column_stack([las.x, las.y, las.z]), z["xyz"], atol=1e-3)
    assert set(np.unique(np.asarray(las.classification))) == {1, 2}


def test_sparse_cloud_warns_and_dense_does_not(tmp_path, capsys):
    a = _write_ply(tmp_path / "air.ply", _airborne())
    assert main(["maps", str(a), "--out", str(tmp_path / "air"), "--no-png"]) == 0
    err = capsys.readouterr().err
    assert "warning: cloud too sparse for the ground filter" in err and "ground.cell_m" in err
    s = _summary(tmp_path / "air")
    assert s["sparsity"]["sparse"] and s["sparsity"]["single_point_share"] == 1.0 and len(s["warnings"]) == 1
    d = _write_ply(tmp_path / "dense.ply", _plane_and_box())
    assert main(["maps", str(d), "--out", str(tmp_path / "dense"), "--no-png"]) == 0
    assert "warning" not in capsys.readouterr().err
    s = _summary(tmp_path / "dense")
    assert not s["sparsity"]["sparse"] and s["sparsity"]["single_point_share"] < 0.1 and s["warnings"] == []
    # a coarser ground filter fits the sparse cloud: no warning
    assert main(["maps", str(a), "--out", str(tmp_path / "air40"), "--no-png", "--set", "ground.cell_m=40"]) == 0
    assert "warning" not in capsys.readouterr().err

