"""Cover extensions, hand-checkable cases: grazing facade columns linked
(``CoverConfig.facade_link_m``), overhang cells high above the fused ground
(``cell_base_max_m``), the height test on the top above ground
(``h_top_base_max_m``), completed discs that do not block (``TraversabilityConfig.
completion_blocks``), and bad config. All five are on by default; each test switches one on
from ``EXTENSIONS_OFF`` (all five off) so it is checked on its own."""
import math
from dataclasses import replace

import numpy as np
import pytest

from encomp.errors import ConfigError
from encomp.grid import GridSpec
from encomp.perception import CoverConfig, PerceptionConfig, TraversabilityConfig, cover_mask, process_scan
from encomp.perception.layers import CellStats, build_layers, high_cover_cells
from encomp.perception.synthetic import lattice_ground

from tests.perception._configs import EXTENSIONS_OFF, with_cover
from tests.perception.test_perception_round import ON, cylinder_scene, fused


def columns_scene(ys, xs=None):
    """Vertical columns of 7 returns (0.35–2.15 m) on flat ground: a far facade seen edge-on."""
    xs = [10.0] * len(ys) if xs is None else xs
    z = np.linspace(0.35, 2.15, 7)
    cols = [np.column_stack([np.full(7, x), np.full(7, y), z]) for x, y in zip(xs, ys)]
    return np.concatenate([lattice_ground(-2, 14, -4, 8, 0.25)] + cols)


def n_cover_columns(points, config):
    res = process_scan(points, config)
    return int(np.count_nonzero(res.cluster_stats.is_cover)), int(np.count_nonzero(res.is_cover))


FACADE = with_cover(facade_link_m=2.0)


def test_facade_columns_on_a_line_are_linked_into_cover():
    pts = columns_scene([0.0, 1.2, 2.4, 3.6])
    # each column is its own cluster, too thin for v_min: no cover without the links
    assert n_cover_columns(pts, EXTENSIONS_OFF) == (0, 0)
    assert n_cover_columns(pts, FACADE) == (4, 28)


def test_facade_needs_enough_columns_on_a_line_within_the_link():
    assert n_cover_columns(columns_scene([0.0, 1.2]), FACADE) == (0, 0)  # 2 columns: fewer than 3
    assert n_cover_columns(columns_scene([0.0, 2.5, 5.0]), FACADE) == (0, 0)  # 2.5 m apart > 2 m link
    zigzag = columns_scene([0.0, 1.0, 2.0, 3.0], xs=[10.0, 10.8, 10.0, 10.8])  # 0.4 m off any line
    assert n_cover_columns(zigzag, FACADE) == (0, 0)
    assert n_cover_columns(columns_scene([0.0, 1.0, 2.0, 3.0]), FACADE) == (4, 28)  # the same on a line


def stats_with_cover_cell(zcov_min):
    grid = GridSpec(0.0, 0.0, 0.5, (7, 7))
    s = CellStats.empty(grid)
    s.n_all[:] = 4
    s.n_band[:] = 4
    s.n_band_ground[:] = 4
    s.g_n[:] = 4
    s.g_sum[:] = 0.0  # ground at z = 0 m
    s.g_min[:] = 0.0
    s.zmax[:] = 0.0
    s.n_band[3, 3] = 6
    s.n_band_ground[3, 3] = 0
    s.n_cover[3, 3] = 6
    s.zmax[3, 3] = zcov_min + 1.0
    s.zcov_min[3, 3] = zcov_min
    return s


def test_high_cover_cells_kernel():
    zc = np.full((4, 4), np.inf)
    zc[0, 0] = 3.0
    zc[3, 3] = 3.0
    zc[1, 1] = 1.0
    gz = np.full((4, 4), np.nan)
    gz[0, 1] = 0.0  # known next to (0,0) and (1,1); (3,3) has none within one cell
    out = high_cover_cells(zc, gz, 1, 2.5)
    assert out[0, 0] and not out[1, 1] and not out[3, 3]
    assert np.count_nonzero(out) == 1


@pytest.mark.parametrize("zcov,expect_cover", [(3.0, 0.0), (1.0, 1.0)])
def test_cell_base_max_drops_cover_high_above_the_fused_ground(zcov, expect_cover):
    s = stats_with_cover_cell(zcov)
    on = with_cover(cell_base_max_m=2.5)
    assert build_layers(s, on)["cover"][3, 3] == expect_cover
    assert build_layers(s, EXTENSIONS_OFF)["cover"][3, 3] == 1.0  # off: kept


def test_h_top_base_max_passes_a_fragment_whose_top_clears_h_min():
    n = np.array([20, 20, 20])
    h = np.array([0.45, 0.45, 0.45])  # rings 0.35–0.80 m, 0.55–1.00 m, 0.20–0.65 m
    base = np.array([0.35, 0.55, 0.0])
    vol, dens = np.ones(3), np.full(3, 20.0)
    np.testing.assert_array_equal(cover_mask(n, h, vol, dens, base, EXTENSIONS_OFF.cover), [False, False, False])
    cfg = CoverConfig(h_top_base_max_m=0.4)
    # first: base ≤ 0.4, top 0.80 ≥ 0.5; second: base 0.55 > 0.4; third: top 0.45 < 0.5
    np.testing.assert_array_equal(cover_mask(n, h, vol, dens, base, cfg), [True, False, False])


def test_completed_disc_is_cover_but_does_not_block_without_returns():
    pts = cylinder_scene()
    nb = replace(ON, traversability=TraversabilityConfig(completion_blocks=False))
    fm, mm = fused(pts)
    fm2, mm2 = fused(pts, nb)
    ij = fm.grid.world_to_cell(np.array([7.0, 0.25]))  # behind the drum's centre, never seen
    i, j = int(ij[0]), int(ij[1])
    assert mm["cover"][i, j] == 1.0 and mm2["cover"][i, j] == 1.0
    assert mm["traversable"][i, j] == 0.0  # completion_blocks True: completed cover blocks
    assert not mm2["traversable"][i, j] == 0.0  # False (the default): unknown, not blocked (no return there)
    np.testing.assert_array_equal(mm["cover"], mm2["cover"])  # the cover layer is the same
    # the near face (cover returns) still blocks
    face = fm.grid.world_to_cell(np.array([5.4, 0.25]))
    assert mm2["traversable"][int(face[0]), int(face[1])] == 0.0
    assert fm2.stats.fill_w.sum() > 0 and fm.stats.fill_w.sum() == fm2.stats.fill_w.sum()


def test_defaults_turn_the_five_extensions_on():
    c = CoverConfig()
    assert (c.round_max_radius_m, c.cell_base_max_m, c.facade_link_m, c.h_top_base_max_m) == (2.5, 2.5, 2.0, 0.4)
    assert TraversabilityConfig().completion_blocks is False
    o = EXTENSIONS_OFF.cover
    assert o.round_max_radius_m == 0 and math.isinf(o.cell_base_max_m) and o.facade_link_m == 0
    assert EXTENSIONS_OFF.traversability.completion_blocks is True


@pytest.mark.parametrize("field,value", [("facade_link_m", -1.0), ("facade_link_m", float("nan")),
                                         ("cell_base_max_m", 0.0), ("cell_base_max_m", float("nan")),
                                         ("cell_base_max_m", -2.0), ("cell_base_max_m", "high"),
                                         ("h_top_base_max_m", -0.1)])
def test_bad_extension_config_names_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        CoverConfig(**{field: value})


def test_diag_config_overrides():
    from encomp.perception import config_with

    c = config_with(PerceptionConfig(), ["cover.cell_base_max_m=2.5", "traversability.completion_blocks=false",
                                         "cover.cell_base_max_m=inf", "shelter_radius_m=3"])
    assert math.isinf(c.cover.cell_base_max_m) and c.traversability.completion_blocks is False
    assert c.shelter_radius_m == 3
    from encomp.errors import InputError

    with pytest.raises(InputError, match="cover.nope"):
        config_with(PerceptionConfig(), ["cover.nope=1"])


def test_config_with_lives_in_the_perception_config():
    from encomp.errors import ConfigError, InputError
    from encomp.evaluation import perception as evaluation_perception
    from encomp.perception import PerceptionConfig, config_with

    assert not hasattr(evaluation_perception, "config_with")  # one parser, for eval and maps
    c = config_with(PerceptionConfig(), ["cover.h_min_m=0.6", "ground.cell_m=2"])
    assert c.cover.h_min_m == 0.6 and c.ground.cell_m == 2
    with pytest.raises(InputError, match=r"'ground\.cell_m'.*SUB\.FIELD=VALUE"):
        config_with(PerceptionConfig(), ["ground.cell_m"])
    with pytest.raises(InputError, match=r"'ground=1'.*SUB\.FIELD"):
        config_with(PerceptionConfig(), ["ground=1"])
    with pytest.raises(ConfigError, match=r"'ground\.cell_m=abc'.*cell_m"):
        config_with(PerceptionConfig(), ["ground.cell_m=abc"])


def test_iou_breakdown_splits_misses_and_extras():
    from encomp.evaluation.perception_diag import iou_breakdown
    from encomp.maps import MultiMap

    grid = GridSpec(0.0, 0.0, 1.0, (6, 6))
    truth = np.zeros((6, 6), bool)
    truth[1:3, 1:3] = True  # a 2×2 bush (kind code 5)
    frac = truth.astype(float)
    frac[3, 1] = 0.1  # a partial cell next to it
    kind = np.where(frac > 0, 5, 0).astype(np.int8)
    cover = np.full((6, 6), np.nan)
    cover[1, 1] = 1.0  # hit
    cover[1, 2] = 0.2  # seen, diluted miss
    cover[2, 1] = 0.0  # seen, empty miss
    # cover[2, 2] NaN: an unseen miss, out of the IoU
    cover[3, 1] = 1.0  # extra on the partial cell
    cover[5, 5] = 1.0  # extra far from the bush
    cover[0, 5] = 0.0  # open ground seen
    s = CellStats.empty(grid)
    s.n_cover[1, 1] = 3
    s.n_cover[1, 2] = 1
    mm = MultiMap(grid, {"cover": cover})
    out = iou_breakdown(mm, {"footprint": truth, "fraction": frac, "kind": kind}, PerceptionConfig(), s)
    assert out["n_hit"] == 1 and out["n_union"] == 5  # hit + 2 seen misses + 2 extras
    assert out["iou"] == pytest.approx(0.2)
    b = out["per_kind"]["bush"]
    assert (b["truth"], b["truth_seen"], b["hit"], b["miss_unseen"], b["miss_empty"], b["miss_diluted"]) == (
        4, 3, 1, 1, 1, 1)
    assert out["extra"]["partial"] == 1 and out["extra"]["far"] == 1 and out["extra"]["near"] == 0
    assert out["false_cover_rate"] == pytest.approx(2 / 3)  # 2 of the 3 seen open cells
