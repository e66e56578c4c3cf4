"""Training: resume equality, kill -9 mid-run, checkpoint round trip without pickles, bad checkpoints."""
import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from encomp.errors import ConfigError, InputError
from encomp.geometry import Pose2
from learned.checkpoint import CheckpointError, load_critic_files
from learned.critic import Critic, CriticState, ObservationSpecError
from learned.spec import CQLConfig
from learned.train import TrainConfig, train

SMALL = CQLConfig(batch_size=32, hidden=32, conv_channels=(8, 8), n_sampled_actions=4)
SMALL_CONT = CQLConfig(batch_size=32, hidden=32, conv_channels=(8, 8), n_sampled_actions=4, action_mode="continuous")


def _tcfg(steps, **kw):
    return TrainConfig(steps=steps, ckpt_every=kw.pop("ckpt_every", 5), log_every=2, eval_every=kw.pop("eval_every", 5),
                       eval_max=64, **kw)


def test_resume_gives_the_same_weights(tiny_dataset, tmp_path):
    a = train(tiny_dataset, tmp_path / "a", SMALL, _tcfg(10), progress=False)
    train(tiny_dataset, tmp_path / "b", SMALL, _tcfg(10), progress=False, stop_after=5)
    b = train(tiny_dataset, tmp_path / "b", SMALL, _tcfg(10), progress=False)
    assert b.resumed_from == 5
    wa = load_file(str(a.critic_json.with_suffix(".safetensors")))
    wb = load_file(str(b.critic_json.with_suffix(".safetensors")))
    assert wa.keys() == wb.keys()
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k
    rows = (tmp_path / "b" / "scalars.csv").read_text().strip().splitlines()
    steps = [int(r.split(",")[0]) for r in rows[1:]]
    assert steps == sorted(set(steps)) and steps[-1] == 10


def test_critic_round_trip_and_rank_order(tiny_dataset, tmp_path):
    r = train(tiny_dataset, tmp_path / "c", SMALL_CONT, _tcfg(4), progress=False)
    meta = json.loads(r.critic_json.read_text())
    assert meta["obs_spec"]["crop_cells"] == 16 and "map_mean" in meta["normalization"]
    assert meta["training"]["seed"] == 0 and meta["training"]["n_transitions"] > 0
    critic = Critic.from_checkpoint(r.critic_json)
    spec = critic.obs_spec
    rng = np.random.default_rng(0)
    state = CriticState(rng.random((3, 16, 16)).astype(np.float32), np.array([8.0, 2.0], np.float32), Pose2(0, 0, 0))
    acts = np.array([[0.5, 0.0], [1.0, 1.0], [2.0, -1.5], [0.0, 0.3]])
    rk = critic.rank_actions(state, acts)
    q = critic.q_values(state, acts)
    assert np.allclose(rk.q_min, q.min(axis=1))
    assert np.all(np.diff(rk.q_min[rk.order]) <= 0)  # best (highest Q_min) first
    # the same twin reloaded from disk scores identically
    again = Critic.from_checkpoint(r.critic_json)
    assert np.allclose(again.q_values(state, acts), q)
    # paths: rank uses the action each path implies
    paths = [np.array([[0, 0], [10 * np.cos(t), 10 * np.sin(t)]]) for t in (-1.0, 0.0, 1.0)]
    rp = critic.rank(state, paths)
    assert sorted(rp.order.tolist()) == [0, 1, 2]
    assert np.allclose(rp.q_min, critic.q_values(state, rp.actions).min(1))
    with pytest.raises(InputError, match="empty"):
        critic.rank(state, [])
    with pytest.raises(ObservationSpecError, match="obs_spec"):
        critic.q_values(CriticState(np.zeros((3, 32, 32), np.float32), state.goal_r, state.pose), acts)
    with pytest.raises(InputError, match="NaN"):
        bad = state.maps.copy()
        bad[0, 0, 0] = np.nan
        critic.q_values(CriticState(bad, state.goal_r, state.pose), acts)


def test_loading_never_unpickles(tiny_dataset, tmp_path, monkeypatch):
    r = train(tiny_dataset, tmp_path / "p", SMALL, _tcfg(2), progress=False)
    import pickle

    def boom(*a, **k):
        raise AssertionError("unpickling attempted")

    monkeypatch.setattr(pickle, "load", boom)
    monkeypatch.setattr(pickle, "loads", boom)
    monkeypatch.setattr(torch, "load", boom)
    Critic.from_checkpoint(r.critic_json)


def test_bad_checkpoints_raise_typed_errors(tiny_dataset, tmp_path):
    r = train(tiny_dataset, tmp_path / "x", SMALL, _tcfg(2), progress=False)
    w = r.critic_json.with_suffix(".safetensors")
    data = w.read_bytes()
    w.write_bytes(data[: len(data) // 2])  # truncated
    with pytest.raises(CheckpointError, match=w.name):
        load_critic_files(r.critic_json)
    w.write_bytes(data[:-8] + b"\x00" * 8)  # corrupted
    with pytest.raises(CheckpointError, match="SHA-256"):
        load_critic_files(r.critic_json)
    w.write_bytes(data)
    meta = json.loads(r.critic_json.read_text())
    r.critic_json.write_text(r.critic_json.read_text()[:50])
    with pytest.raises(CheckpointError, match="JSON"):
        load_critic_files(r.critic_json)
    # version mismatch warns, still loads
    meta["library_version"] = "0.0.0-old"
    r.critic_json.write_text(json.dumps(meta))
    with pytest.warns(UserWarning, match="0.0.0-old"):
        load_critic_files(r.critic_json)
    # a spec that does not fit the weights
    meta["library_version"] = __import__("encomp").__version__
    meta["obs_spec"]["crop_cells"] = 32
    r.critic_json.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="shape"):
        load_critic_files(r.critic_json)
    with pytest.raises(CheckpointError, match="no such"):
        load_critic_files(tmp_path / "missing.json")


def test_config_change_on_resume_is_refused(tiny_dataset, tmp_path):
    train(tiny_dataset, tmp_path / "r", SMALL, _tcfg(4, ckpt_every=2), progress=False, stop_after=2)
    other = CQLConfig(batch_size=32, hidden=32, conv_channels=(8, 8), n_sampled_actions=4, alpha=1.0)
    with pytest.raises(ConfigError, match="different CQLConfig"):
        train(tiny_dataset, tmp_path / "r", other, _tcfg(4), progress=False)


_RUNNER = ("import argparse, sys; from encomp.cli import train; p = argparse.ArgumentParser(); "
           "s = p.add_subparsers(); train.register(s); a = p.parse_args(sys.argv[1:]); sys.exit(a.func(a))")


def test_kill_minus_9_mid_run_then_resume(tiny_dataset, tmp_path):
    out = tmp_path / "k"
    args = [sys.executable, "-c", _RUNNER, "train", str(tiny_dataset), "--out", str(out), "--steps", "400",
            "--batch-size", "32", "--hidden", "32", "--ckpt-every", "3", "--eval-every", "1000", "--log-every", "1",
            "--no-progress", "--threads", "1"]
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    t0 = time.time()
    while time.time() - t0 < 60 and not (out / "latest.json").exists():
        time.sleep(0.05)
    time.sleep(0.3)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert (out / "latest.json").exists(), proc.stderr.read().decode()[-2000:]
    killed_at = json.loads((out / "latest.json").read_text())["step"]
    assert 0 < killed_at < 400
    args[args.index("--steps") + 1] = str(killed_at + 3)
    done = subprocess.run(args, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"resumed from {killed_at}" in done.stdout
    assert json.loads((out / "latest.json").read_text())["step"] == killed_at + 3
    Critic.from_checkpoint(out / "critic.json")


def test_bad_train_config():
    with pytest.raises(ConfigError, match="steps"):
        TrainConfig(steps=0)
    with pytest.raises(ConfigError, match="action_mode"):
        CQLConfig(action_mode="tabular")


def test_default_critic_loads_and_ranks():
    from learned import load_default_critic

    critic = load_default_critic()
    t = critic.meta["training"]
    assert t["command"].startswith("encomp train") and t["n_transitions"] > 0 and t["wall_s"] > 0
    spec = critic.obs_spec
    state = CriticState(np.zeros((len(spec.map_channels), spec.crop_cells, spec.crop_cells), np.float32),
                        np.array([10.0, 0.0], np.float32), Pose2(0, 0, 0))
    r = critic.rank(state, [np.array([[0, 0], [10, 0]]), np.array([[0, 0], [0, 10]])])
    assert sorted(r.order.tolist()) == [0, 1]


def test_discrete_critic_interpolates_between_grid_actions(tiny_dataset, tmp_path):
    cfg = CQLConfig(batch_size=32, hidden=32, conv_channels=(8, 8), action_mode="discrete")
    r = train(tiny_dataset, tmp_path / "d", cfg, _tcfg(2), progress=False)
    critic = Critic.from_checkpoint(r.critic_json)
    state = CriticState(np.zeros((3, 16, 16), np.float32), np.array([8.0, 2.0], np.float32), Pose2(0, 0, 0))
    grid = cfg.action_space.grid()
    import torch as _t

    with _t.no_grad():
        from learned.networks import build_inputs

        x, vec = build_inputs(_t.from_numpy(state.maps)[None], _t.from_numpy(state.goal_r)[None], critic.obs_spec,
                              critic.files.map_mean, critic.files.map_std)
        q1 = critic.twin.q1.q_all(critic.twin.q1.encode(x, vec))[0].numpy()
    q = critic.q_values(state, grid)
    assert np.allclose(q[:, 0], q1, atol=1e-5)  # grid actions get their own value
    mid = (grid[0] + grid[1]) / 2  # halfway between two ω bins at the same v
    assert critic.q_values(state, mid[None])[0, 0] == pytest.approx((q1[0] + q1[1]) / 2, abs=1e-5)
