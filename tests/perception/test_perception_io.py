"""Real point-cloud formats (LAS, LAZ, PCD, PLY), the `encomp maps` command, and bad input."""
import argparse
import os

import numpy as np
import pytest

from encomp.errors import InputError
from encomp.geometry import Pose2
from encomp.grid import GridSpec
from encomp.perception import FusedMap, clean_points, maps_from_points, process_scan, read_point_cloud
from encomp.perception.synthetic import lattice_box, lattice_ground


def _cloud():
    return np.concatenate([lattice_ground(-5, 5, -5, 5, 0.2, exclude=[(0, 1, 0, 1)]),
                           lattice_box(0.02, 0.98, 0.02, 0.98, 0.0, 1.0, 0.1)])


def _write_las(path, pts):
    import laspy

    hdr = laspy.LasHeader(point_format=3, version="1.2")
    hdr.scales = np.array([0.001, 0.001, 0.001])
    hdr.offsets = pts.min(axis=0)
    las = laspy.LasData(hdr)
    las.x, las.y, las.z = pts[:, 0], pts[:, 1], pts[:, 2]
    las.write(str(path))


def _write_o3d(path, pts):
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    assert o3d.io.write_point_cloud(str(path), pcd, write_ascii=str(path).endswith(".pcd"))


@pytest.mark.parametrize("suffix", [".las", ".laz", ".pcd", ".ply"])
def test_real_formats_round_trip_and_feed_the_same_pipeline(tmp_path, suffix):
    pts = _cloud()
    path = tmp_path / f"cloud{suffix}"
    (_write_las if suffix in (".las", ".laz") else _write_o3d)(path, pts)
    got = read_point_cloud(path)
    assert got.shape == pts.shape
    np.testing.assert_allclose(got, pts, atol=1e-3 if suffix in (".las", ".laz") else 1e-6)
    grid = GridSpec(-5, -5, 0.5, (20, 20))
    a, b = maps_from_points(got, grid), maps_from_points(pts, grid)
    np.testing.assert_array_equal(a["cover"] >= 0.5, b["cover"] >= 0.5)


def test_cli_maps_writes_png_and_npz(tmp_path):
    from encomp.cli import maps as cli_maps

    path = tmp_path / "c.laz"
    _write_las(path, _cloud())
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    cli_maps.register(sub)
    out = tmp_path / "out"
    args = parser.parse_args(["maps", str(path), "--out", str(out), "--goal", "4", "4"])
    assert args.func(args) == 0
    z = np.load(out / "maps.npz")
    assert tuple(z["grid_shape"]) == (20, 20)
    for name in ("height", "cover", "shelter", "traversable", "goal_dist", "goal_angle"):
        assert z[f"layer_{name}"].shape == (20, 20)
        assert (out / f"{name}.png").stat().st_size > 1000
    assert (z["layer_cover"] >= 0.5).sum() == 4


def test_truncated_and_garbage_las_are_typed_errors_naming_the_path(tmp_path):
    good = tmp_path / "good.las"
    _write_las(good, _cloud())
    data = good.read_bytes()
    trunc = tmp_path / "trunc.las"
    trunc.write_bytes(data[: len(data) // 2])
    garbage = tmp_path / "garbage.laz"
    garbage.write_bytes(b"not a las file at all" * 10)
    for p in (trunc, garbage):
        with pytest.raises(InputError, match=str(p.name)):
            read_point_cloud(p)


def test_truncated_pcd_and_bad_ply_are_typed_errors(tmp_path):
    good = tmp_path / "good.pcd"
    _write_o3d(good, _cloud())
    text = good.read_bytes()
    trunc = tmp_path / "trunc.pcd"
    trunc.write_bytes(text[: len(text) // 2])
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"hello world\n")
    for p in (trunc, bad):
        with pytest.raises(InputError, match=p.name):
            read_point_cloud(p)


def test_unknown_suffix_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="unsupported"):
        read_point_cloud(tmp_path / "x.xyz")
    with pytest.raises(InputError, match="no such file"):
        read_point_cloud(tmp_path / "missing.las")


@pytest.mark.parametrize("bad", [np.zeros((5, 2)), np.zeros((2, 3, 3)), np.zeros(7), [["a", "b", "c"]], "xyz"])
def test_wrong_shape_or_type_is_typed_error_naming_argument(bad):
    with pytest.raises(InputError, match="points"):
        process_scan(bad)


def test_empty_cloud_is_valid_empty_result():
    res = process_scan(np.zeros((0, 3)))
    assert res.n_cover_objects == 0 and len(res.is_cover) == 0
    mm = maps_from_points(np.zeros((0, 3)), GridSpec(0, 0, 0.5, (4, 4)))
    for name in ("height", "cover", "traversable", "shelter"):
        assert np.all(np.isnan(mm[name]))


def test_nan_and_inf_rows_are_dropped_and_counted():
    pts = _cloud()
    dirty = pts.copy()
    dirty[::50, 0] = np.nan
    dirty[1::50, 2] = np.inf
    dirty[2::50, 1] = -np.inf
    finite = np.isfinite(dirty).all(axis=1)
    res = process_scan(dirty)
    assert res.n_dropped == int((~finite).sum()) > 0
    clean = clean_points(dirty)
    assert np.isfinite(clean.points).all() and clean.n_dropped == res.n_dropped
    grid = GridSpec(-5, -5, 0.5, (20, 20))
    a, b = maps_from_points(dirty, grid), maps_from_points(dirty[finite], grid)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])


def test_cloud_wider_than_max_extent_is_typed_error_unless_cropped():
    pts = np.concatenate([_cloud(), [[-1e6, 0.0, 0.0]]])
    with pytest.raises(InputError, match="max_extent_m"):
        process_scan(pts)
    res = process_scan(pts, bounds_xy_m=(-10, -10, 10, 10))
    assert res.n_cropped == 1


def test_points_outside_grid_are_skipped():
    pts = np.concatenate([_cloud(), [[100.0, 100.0, 5.0], [-1e6, 0.0, 0.0]]])
    grid = GridSpec(-5, -5, 0.5, (20, 20))
    a = maps_from_points(pts, grid)
    b = maps_from_points(_cloud(), grid)
    np.testing.assert_array_equal(a["height"], b["height"])


def test_all_ground_scan_has_no_cover_but_is_observed():
    res = process_scan(lattice_ground(-5, 5, -5, 5, 0.2))
    assert res.clusters.n_clusters == 0 and res.n_cover_objects == 0
    mm = maps_from_points(lattice_ground(-5, 5, -5, 5, 0.2), GridSpec(-5, -5, 0.5, (20, 20)))
    assert np.all(mm["cover"] == 0.0) and np.all(mm["traversable"] == 1.0)


def test_loop_never_crashes_on_a_mix_of_bad_scans():
    fused = FusedMap(size_m=20.0, resolution_m=0.5)
    rng = np.random.default_rng(0)
    scans = [np.zeros((0, 3)), np.full((10, 3), np.nan), np.full((3, 3), np.inf), _cloud(),
             rng.normal(0, 1e6, (100, 3)), np.ones((1, 3)), np.zeros((50, 3)), _cloud() + [1e5, 0, 0]]
    for k, s in enumerate(scans):
        fused.update(s, Pose2(0.1 * k, 0, 0))
        mm = fused.to_multimap(goal_xy_m=(5, 5))
        c = mm["cover"]
        assert np.all((c[np.isfinite(c)] >= 0) & (c[np.isfinite(c)] <= 1))
    assert fused.n_scans == len(scans)


def test_bad_pose_and_goal_are_typed_errors():
    fused = FusedMap(size_m=20.0, resolution_m=0.5)
    with pytest.raises(InputError, match="pose"):
        fused.update(_cloud(), (0, 0, 0))
    with pytest.raises(InputError, match="goal_xy_m"):
        fused.to_multimap(goal_xy_m=(np.nan, 1))
    with pytest.raises(InputError, match="size_m"):
        FusedMap(size_m=-1)
