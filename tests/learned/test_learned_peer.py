"""The d3rlpy peer comparison (learned.peer_compare): a tiny run end to end.

d3rlpy lives in a separate venv (it pins gymnasium==1.0.0): in the main venv the
in-process test skips; it then runs the same tiny comparison with the peer venv's
python when one exists (``.venv-peer/bin/python`` or ``$ENCOMP_PEER_PYTHON``).
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from learned.peer_compare import _kendall_tau, agreement, d3rlpy_available, metrics

ROOT = Path(__file__).resolve().parents[2]


def _peer_python() -> str | None:
    p = os.environ.get("ENCOMP_PEER_PYTHON") or str(ROOT / ".venv-peer" / "bin" / "python")
    return p if Path(p).is_file() else None


@pytest.fixture(scope="module")
def tiny_critic(tiny_dataset, tmp_path_factory):
    from learned.spec import CQLConfig
    from learned.train import TrainConfig, train

    out = tmp_path_factory.mktemp("peer_critic")
    r = train(tiny_dataset, out, CQLConfig(batch_size=32, hidden=32, conv_channels=(8, 8)),
              TrainConfig(steps=6, eval_every=6, ckpt_every=6, log_every=3, seed=1), progress=False)
    return r.critic_json


def _check(res: dict) -> None:
    assert res["steps"] == 6 and res["n_heldout"] > 0 and res["n_train"] > res["n_heldout"]
    for side in ("ours_metrics", "peer_metrics"):
        m = res[side]
        assert np.isfinite(m["td_mse"]) and m["td_mse"] >= 0
        assert m["gap"] == pytest.approx(m["q_data"] - m["q_uniform"])
    ag = res["agreement"]
    assert -1.0 <= ag["kendall_tau_mean"] <= 1.0 and 0.0 <= ag["top1_agreement_16"] <= 1.0


def test_peer_compare_tiny_in_process(tiny_dataset, tiny_critic, tmp_path):
    if not d3rlpy_available():
        pytest.skip("d3rlpy not installed in this venv (it lives in .venv-peer; see the subprocess test)")
    from learned.peer_compare import main

    out = tmp_path / "peer.json"
    assert main([str(tiny_dataset), "--ours", str(tiny_critic), "--out", str(out), "--threads", "1"]) == 0
    _check(json.loads(out.read_text()))


def test_peer_compare_tiny_in_peer_venv(tiny_dataset, tiny_critic, tmp_path):
    py = _peer_python()
    if d3rlpy_available():
        pytest.skip("d3rlpy importable here: the in-process test covers it")
    if py is None:
        pytest.skip("no peer venv with d3rlpy (.venv-peer/bin/python or $ENCOMP_PEER_PYTHON)")
    out = tmp_path / "peer.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run([py, "-m", "learned.peer_compare", str(tiny_dataset), "--ours", str(tiny_critic),
                        "--out", str(out), "--threads", "1"], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    _check(json.loads(out.read_text()))


def test_kendall_tau_and_metrics_by_hand():
    assert _kendall_tau(np.array([1.0, 2, 3]), np.array([10.0, 20, 30])) == pytest.approx(1.0)
    assert _kendall_tau(np.array([1.0, 2, 3]), np.array([3.0, 2, 1])) == pytest.approx(-1.0)
    q = np.array([[1.0, 3.0], [2.0, 0.0]])
    m = metrics(q, np.zeros_like(q), np.array([1, 0]), np.array([3.0, 2.0]), np.array([1.0, 0.0]), 0.9,
                np.array([1.0, 2.0]))
    assert m["td_mse"] == pytest.approx(0.0) and m["gap"] == pytest.approx(2.5 - 1.5)
    ag = agreement(q, q, np.random.default_rng(0), k_subset=2, n_subsets=2)
    assert ag["top1_agreement_grid"] == 1.0 and ag["top1_agreement_16"] == 1.0
