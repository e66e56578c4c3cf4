"""Regression guard of the perception figures against the simulator's ground truth
(the full figures: ``python -m encomp.evaluation.perception``)."""
import numpy as np
import pytest

pytest.importorskip("open3d")


def test_urban_two_scans_cover_and_height_against_truth():
    from encomp.evaluation.perception import evaluate_perception

    s, mm, truth = evaluate_perception("urban", n_scans=2)
    assert s.n_observed_cells > 1000
    assert s.cover_iou > 0.7
    assert s.false_cover_rate < 0.02
    assert s.height_median_abs_err_m < 0.1
    c = mm["cover"]
    assert np.all((c[np.isfinite(c)] >= 0) & (c[np.isfinite(c)] <= 1))
    # the figures with partial cells left out, on observable tops, and traversability vs solids
    assert 0.7 < s.cover_iou_core <= 1.0 and 0.0 <= s.false_cover_rate_core <= s.false_cover_rate + 1e-12
    assert 0 < s.n_top_seen_cells <= int(np.isfinite(mm["height"]).sum())
    assert s.height_median_abs_err_top_seen_m < 0.1
    assert 0.0 <= s.trav_blocked_free_rate < 0.05 and 0.0 <= s.trav_free_in_solid_rate < 0.05
    u = mm["underside"]
    assert np.all(np.isnan(u) | (u <= mm["height"] + 1e-9))
