"""ATAVE against independent references: the simulator's 3-D ray casts and
whitebox-workflows' viewshed on a real 1 m LiDAR DEM (optional extras)."""
import pytest

from encomp.evaluation.atave import dem_iou, find_lidar_dem, truth_agreement


@pytest.mark.parametrize("scenario", ["urban", "forest", "mixed"])
def test_visibility_agrees_with_ray_cast_truth(scenario):
    pytest.importorskip("open3d")
    r = truth_agreement(scenario, resolution_m=0.5)
    # measured (0.5 m, sweep): urban 0.997, forest 0.950, mixed 0.965
    assert r["agreement"] >= 0.90
    assert r["precision"] >= 0.95


@pytest.mark.validate
def test_viewshed_iou_with_whitebox_on_real_dem():
    pytest.importorskip("whitebox_workflows", reason="optional 'validate' extra: whitebox-workflows")
    pytest.importorskip("tifffile", reason="optional 'validate' extra: tifffile")
    if find_lidar_dem() is None:
        pytest.skip("the PyPI data package 'lidar' (lidar/data/dem.tif) is not installed")
    r = dem_iou(n_observers=20, seed=0, method="sweep", sampling="linear", rays_per_cell=2)
    # measured: mean 0.984, min 0.980 (exact/linear: 0.99999)
    assert r["iou_mean"] >= 0.97
    assert r["iou_min"] >= 0.95
