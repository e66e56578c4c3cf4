"""Smoke tests of the foundation commands, run as a user runs them (subprocess)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest


def encomp(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "encomp", *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_demo_writes_png_and_summary(tmp_path):
    out = tmp_path / "demo"
    r = encomp("demo", "--scenario", "urban", "--out", str(out), "--max-time", "4")
    assert r.returncode == 0, r.stderr
    assert str(out.resolve()) in r.stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["scenario"] == "urban" and 0.0 <= s["exposure_pct"] <= 100.0
    assert {"n_collisions", "reached_goal", "time_s", "length_m", "cover_pct", "straight_line"} <= set(s)
    assert s["planner"] == "encomp" and s["error"] is None and s["time_s"] == pytest.approx(4.0)
    assert (out / "top_view.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "run.npz").exists() and (out / "replay_summary.png").exists()


def test_demo_on_own_scenario_file_then_replay_elsewhere_after_it_is_gone(tmp_path):
    from encomp.sim import load_scenario

    own = tmp_path / "worlds" / "own.toml"
    own.parent.mkdir()
    own.write_text(Path(load_scenario("urban").source).read_text().replace('name = "urban"', 'name = "own"'))
    out = tmp_path / "demo"
    r = encomp("demo", "--scenario", str(own), "--out", str(out), "--max-time", "3")
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "summary.json").read_text())["scenario"] == "own"
    assert (out / "replay_summary.png").stat().st_size > 10_000
    own.unlink()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    rp = encomp("replay", str(out / "run.npz"), "--out", "rp", "--stride", "10", "--no-mcap", cwd=elsewhere)
    assert rp.returncode == 0, rp.stderr
    assert (elsewhere / "rp" / "summary.png").stat().st_size > 10_000


def test_scenario_show(tmp_path):
    png = tmp_path / "u.png"
    r = encomp("scenario", "show", "scenarios/urban.toml", "--out", str(png))
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 10_000


def test_bench_json_has_sim_figures():
    r = encomp("bench", "--json", "--reps", "3", "--stages", "sim")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["lidar_scan_ms"] > 0 and d["los_truth_ms"] > 0 and d["lidar_rays"] >= 57600


def test_bad_scenario_exits_2_with_message(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[world\n")
    r = encomp("scenario", "show", str(bad))
    assert r.returncode == 2 and "bad.toml" in r.stderr and "malformed" in r.stderr


def test_eval_then_replay(tmp_path):
    out = tmp_path / "ev"
    r = encomp("eval", "--scenarios", "urban", "--planners", "straight-line", "--seeds", "1", "--max-time", "3",
               "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert (out / "table.md").exists() and (out / "plots" / "urban_metrics.png").exists()
    row = json.loads((out / "runs.jsonl").read_text().splitlines()[0])
    rp = encomp("replay", row["log"], "--out", str(tmp_path / "rp"), "--stride", "10")
    assert rp.returncode == 0, rp.stderr
    assert (tmp_path / "rp" / "replay.gif").stat().st_size > 1000
    mcap = (tmp_path / "rp" / "run.mcap").read_bytes()
    assert mcap[:8] == b"\x89MCAP0\r\n"
