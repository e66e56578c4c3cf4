"""``encomp atave show`` and the threat-map plot; ``atave_ms`` in ``encomp bench``."""
import numpy as np
import pytest

from encomp.cli import main
from encomp.grid import GridSpec


def test_plot_writes_png(tmp_path):
    from encomp.plots.atave import save_atave_figure

    g = GridSpec(0.0, 0.0, 1.0, (20, 30))
    rng = np.random.default_rng(0)
    p = save_atave_figure(tmp_path / "a.png", g, rng.random(g.shape), rng.random(g.shape), rng.random(g.shape),
                          vantage_xy=np.array([[3.0, 4.0]]), threats_xy=np.array([[3.0, 4.0]]),
                          routes=[("r", np.array([[0, 0], [10, 20]]), "b")], title="t")
    assert p.exists() and p.stat().st_size > 10_000
    assert not list(tmp_path.glob("*.tmp.png"))


def test_cli_show_scenario(tmp_path, capsys):
    pytest.importorskip("open3d")
    out = tmp_path / "urban.png"
    assert main(["atave", "show", "urban", "--out", str(out), "--resolution", "2.0"]) == 0
    assert out.exists() and out.stat().st_size > 10_000
    text = capsys.readouterr().out
    # the hidden reference route is less exposed than the straight line
    cost = {ln.split(" ∫φ ds=")[0]: float(ln.split("=")[1].split()[0]) for ln in text.splitlines() if "∫φ ds=" in ln}
    assert set(cost) == {"direct", "covert route"} and cost["covert route"] < cost["direct"]


def test_cli_bad_input(capsys):
    assert main(["atave", "show", "urban", "--sigma", "-1"]) == 2
    assert "--sigma must be > 0, got -1" in capsys.readouterr().err
    assert main(["atave", "scaling", "--reps", "0"]) == 2


def test_bench_stage_reports_atave_ms():
    from encomp.bench import STAGES, run_all

    assert "atave" in STAGES
    r = run_all(reps=2, seed=0, stages=["atave"])
    assert r["atave_ms"] > 0 and r["atave_vantage_points"] == 8
