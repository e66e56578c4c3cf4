"""The paper's cover criteria one by one at their thresholds, and the default config's
verdict on typical objects (walls, boxes, trunks, canopies, lone stray points)."""
import numpy as np
import pytest

from encomp.errors import ConfigError
from encomp.perception import (ClusterConfig, CoverConfig, PerceptionConfig, cluster_points, cover_mask,
                               process_scan)
from encomp.perception.synthetic import Box, Canopy, Cylinder, SyntheticScene, Terrain, lattice_ground

CFG = CoverConfig(h_min_m=0.5, d_min_per_m3=2.0, v_min_m3=0.1, min_points=3, max_base_height_m=1.0)
OK = dict(n_points=100, height_m=1.0, volume_m3=1.0, density_per_m3=100.0, base_height_m=0.0)


def verdict(**over):
    kw = {**OK, **over}
    return bool(cover_mask(kw["n_points"], kw["height_m"], kw["volume_m3"], kw["density_per_m3"],
                           kw["base_height_m"], CFG))


def test_all_criteria_met_is_cover():
    assert verdict()


@pytest.mark.parametrize("field, at, below", [
    ("height_m", 0.5, np.nextafter(0.5, 0)),
    ("density_per_m3", 2.0, np.nextafter(2.0, 0)),
    ("volume_m3", 0.1, np.nextafter(0.1, 0)),
    ("n_points", 3, 2),
])
def test_each_criterion_at_threshold_passes_and_just_below_fails(field, at, below):
    assert verdict(**{field: at}) is True
    assert verdict(**{field: below}) is False


def test_base_height_guard_at_threshold():
    assert verdict(base_height_m=1.0) is True
    assert verdict(base_height_m=np.nextafter(1.0, 2)) is False


def test_cluster_quantities_follow_the_paper():
    # one cluster: the 8 corners of a 0.4 x 0.3 x 0.8 box plus its centre (9 points), 0.3 m up
    c = np.array([[x, y, z] for x in (0, 0.4) for y in (0, 0.3) for z in (0, 0.8)] + [[0.2, 0.15, 0.4]], float)
    res = process_scan(np.concatenate([lattice_ground(-3, 4, -3, 4, 0.25, exclude=[(-0.1, 0.5, -0.1, 0.4)]),
                                       c + [0, 0, 0.3]]))
    st = res.cluster_stats
    k = int(np.argmax(st.n_points))
    assert st.n_points[k] == 9
    assert st.height_m[k] == pytest.approx(0.8)
    assert st.volume_m3[k] == pytest.approx(0.4 * 0.3 * 0.8)
    assert st.density_per_m3[k] == pytest.approx(9 / (0.4 * 0.3 * 0.8))
    assert st.base_height_m[k] == pytest.approx(0.3)
    assert st.is_cover[k]


def _cover_objects(objects, rng, n=40_000, grass_m=0.0):
    scene = SyntheticScene(Terrain(0, 0.05, 0.0), objects, (-15, -15, 15, 15), grass_m=grass_m)
    return process_scan(scene.sample(rng, n, object_share=0.3)).n_cover_objects


@pytest.mark.parametrize("obj", [
    Box(0, 0, 10, 8, 6),            # building
    Box(0, 0, 6, 0.3, 1.8),          # wall
    Cylinder(0, 0, 0.2, 4.0),        # tree trunk
    Box(0, 0, 1.2, 1.0, 0.9),        # bush taller than the robot
], ids=["building", "wall", "trunk", "bush"])
def test_default_config_counts_cover(obj):
    assert _cover_objects([obj], np.random.default_rng(1)) == 1


@pytest.mark.parametrize("obj", [
    Box(0, 0, 5, 0.2, 0.15),         # curb
    Canopy(0, 0, 3, 4.0, 7.0),       # overhanging canopy without a trunk
], ids=["curb", "canopy"])
def test_default_config_rejects_non_cover(obj):
    assert _cover_objects([obj], np.random.default_rng(2)) == 0


def test_grass_and_lone_points_are_not_cover():
    rng = np.random.default_rng(4)
    scene = SyntheticScene(Terrain(), [], (-15, -15, 15, 15), grass_m=0.12)
    pts = scene.sample(rng, 30_000)
    lone = np.column_stack([rng.uniform(-14, 14, (20, 2)), rng.uniform(0.5, 3.0, 20)])
    res = process_scan(np.concatenate([pts, lone]))
    assert res.n_cover_objects == 0


def test_tree_with_canopy_is_cover_and_canopy_cells_are_not():
    from encomp.grid import GridSpec
    from encomp.perception import build_layers, scan_stats

    rng = np.random.default_rng(5)
    scene = SyntheticScene(Terrain(), [Cylinder(0.25, 0.25, 0.2, 6.0), Canopy(0.25, 0.25, 3.0, 3.5, 6.0)],
                           (-10, -10, 10, 10))
    res = process_scan(scene.sample(rng, 40_000, object_share=0.4))
    assert res.n_cover_objects == 1
    grid = GridSpec(-10, -10, 0.5, (40, 40))
    mm = build_layers(scan_stats(res, grid), PerceptionConfig())
    cov = mm["cover"] >= 0.5
    assert cov[20, 20]  # trunk cell
    assert cov.sum() <= 4  # canopy above the band is not cover


def test_voxel_and_dbscan_find_the_same_separated_objects():
    rng = np.random.default_rng(6)
    objs = [Box(-8, -8, 2, 2, 2), Box(8, 8, 3, 0.4, 2), Cylinder(-8, 8, 0.3, 4), Box(8, -8, 1, 1, 1)]
    scene = SyntheticScene(Terrain(), objs, (-12, -12, 12, 12))
    pts = scene.sample(rng, 30_000, object_share=0.4)
    a = process_scan(pts, PerceptionConfig())
    b = process_scan(pts, PerceptionConfig(cluster=ClusterConfig(method="dbscan")))
    assert a.n_cover_objects == b.n_cover_objects == 4
    np.testing.assert_array_equal(a.is_cover, b.is_cover)


def test_voxel_clusters_split_and_join_at_one_voxel():
    cfg = ClusterConfig(voxel_xy_m=0.5, voxel_z_m=1.0)
    p = np.array([[0.1, 0.1, 0.1], [0.6, 0.1, 0.1], [1.6, 0.1, 0.1]])  # voxels 0, 1, 3 along x
    lab = cluster_points(p, cfg).labels
    assert lab[0] == lab[1] != lab[2]


@pytest.mark.parametrize("kw", [dict(h_min_m=-1), dict(d_min_per_m3=float("nan")), dict(v_min_m3="x"),
                                dict(min_points=0), dict(band_m=0), dict(max_base_height_m=float("nan"))])
def test_bad_cover_config_is_typed_error_naming_field(kw):
    field = next(iter(kw))
    with pytest.raises(ConfigError, match=field):
        CoverConfig(**kw)


def test_sparse_voxel_fallback_gives_the_same_partition(monkeypatch):
    import encomp.perception.clusters as C

    rng = np.random.default_rng(7)
    pts = np.concatenate([rng.normal([0, 0, 1], 0.3, (200, 3)), rng.normal([5, 5, 1], 0.3, (200, 3)),
                          rng.uniform(-20, 20, (50, 3))])
    a = cluster_points(pts).labels
    monkeypatch.setattr(C, "_DENSE_MAX_VOXELS", 0)
    b = cluster_points(pts).labels
    # same partition: a one-to-one map between label sets
    pairs = set(zip(a.tolist(), b.tolist()))
    assert len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))
