"""Run logs carry their scenario, policy configuration, seed and library version, so they
replay with nothing else; logs from before that still replay when their scenario is found."""
import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

import encomp
from encomp.errors import InputError
from encomp.evaluation.log import load_run_log, save_run_log
from encomp.evaluation.policies import StraightLinePolicy
from encomp.evaluation.runner import run_episode
from encomp.sim import load_scenario, save_scenario


def encomp_cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "encomp", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


def _own_scenario(tmp_path):
    """A scenario file outside the bundled ones (urban with a fourth threat), saved to tmp_path."""
    urban = load_scenario("urban")
    extra = dataclasses.replace(urban.threats[1], waypoints=((60.0, 110.0),))
    path = tmp_path / "worlds" / "own.toml"
    save_scenario(dataclasses.replace(urban, name="own", threats=urban.threats + (extra,)), path)
    return load_scenario(path), path


def _run_log(tmp_path, scn, seed=4):
    rec = run_episode(scn, StraightLinePolicy(0.8), seed, max_time_s=2.0, scan_every=10**9)
    return save_run_log(rec, tmp_path / "logs" / "run.npz")


def _as_old_log(path, scenario_name):
    """Rewrite a log as the first log format wrote it: the scenario only by name."""
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(arrays["meta_json"].tobytes())
    meta = {k: meta[k] for k in ("policy", "seed", "error", "metrics", "wall_s", "stage_ms_median")}
    meta.update(scenario=scenario_name, format="encomp-runlog/1")
    arrays["meta_json"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez_compressed(path, **arrays)
    return path


def test_log_carries_scenario_policy_seed_and_version_and_replays_without_the_file(tmp_path):
    scn, scn_path = _own_scenario(tmp_path)
    log_path = _run_log(tmp_path, scn)
    scn_path.unlink()
    log = load_run_log(log_path)
    assert log.scenario() == scn  # the whole scenario, its source included
    assert len(log.scenario().threats) == 4
    assert log.meta["seed"] == 4 and log.meta["encomp_version"] == encomp.__version__
    assert log.meta["policy_config"] == {"class": "StraightLinePolicy", "name": "straight-line",
                                         "config": {"speed_mps": 0.8}}
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    r = encomp_cli("replay", str(log_path), "--out", "rp", "--stride", "10", cwd=elsewhere)
    assert r.returncode == 0, r.stderr
    assert (elsewhere / "rp" / "replay.gif").stat().st_size > 1000
    assert (elsewhere / "rp" / "run.mcap").read_bytes()[:8] == b"\x89MCAP0\r\n"


def test_log_records_the_navigator_configuration(tmp_path):
    from encomp.navigator import Navigator, NavigatorConfig

    class Stopped(Navigator):
        def act(self, obs):  # the configuration is what matters here, not the drive
            from encomp.types import Action

            return Action(0.0, 0.0, mode="stop")

    nav = Stopped(NavigatorConfig(planner="phi-grid", cover_weight=0.2))
    rec = run_episode(load_scenario("urban"), nav, 0, max_time_s=0.3, scan_every=10**9)
    cfg = load_run_log(save_run_log(rec, tmp_path / "nav.npz")).meta["policy_config"]["config"]
    assert cfg == json.loads(json.dumps(dataclasses.asdict(nav.config)))
    assert cfg["planner"] == "phi-grid" and cfg["cover_weight"] == 0.2


def test_old_log_replays_when_its_scenario_is_found_and_names_both_when_not(tmp_path):
    urban = load_scenario("urban")
    old = _as_old_log(_run_log(tmp_path, urban), "urban")
    assert load_run_log(old).scenario() == urban

    scn, scn_path = _own_scenario(tmp_path)
    lost = _as_old_log(_run_log(tmp_path, scn), "own")
    with pytest.raises(InputError) as ei:
        load_run_log(lost).scenario()
    assert str(lost) in str(ei.value) and "'own'" in str(ei.value)
    assert load_run_log(lost).scenario(scn_path) == scn  # given the file, it replays
    r = encomp_cli("replay", str(lost), "--out", str(tmp_path / "rp"), "--no-mcap", cwd=tmp_path)
    assert r.returncode == 2 and str(lost) in r.stderr and "'own'" in r.stderr
    assert "Traceback" not in r.stderr
