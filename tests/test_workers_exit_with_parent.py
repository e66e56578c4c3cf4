"""A killed parent leaves no pool worker behind (``kill -9`` of ``encomp eval`` / ``dataset collect``)."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

psutil = pytest.importorskip("psutil")

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL of a parent is a POSIX case")


def _workers_left_after_sigkill(code: str, ready=lambda: True, n_workers: int = 2, start_timeout_s: float = 120.0,
                                grace_s: float = 5.0) -> list[int]:
    """Run ``code`` in a parent process, SIGKILL it once its ``n_workers`` pool workers are up and
    ``ready()`` holds, and return the pids of workers still running ``grace_s`` later (killed here
    before returning)."""
    parent = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=str(Path.cwd())),
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    workers: list = []
    try:
        proc = psutil.Process(parent.pid)
        t0 = time.monotonic()
        while time.monotonic() - t0 < start_timeout_s and parent.poll() is None and not (
                len(workers) >= n_workers and ready()):
            workers = [c for c in proc.children() if "spawn_main" in " ".join(_cmdline(c))]
            time.sleep(0.2)
        assert parent.poll() is None and len(workers) >= n_workers and ready(), \
            f"the pool's workers never started: {parent.stderr.read().decode()[-2000:]}"
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=30)
        deadline = time.monotonic() + grace_s
        alive = workers
        while alive and time.monotonic() < deadline:
            time.sleep(0.1)
            alive = [w for w in workers if _running(w)]
        return [w.pid for w in alive]
    finally:
        for w in workers:
            try:
                w.kill()
            except psutil.Error:
                pass
        if parent.poll() is None:
            parent.kill()
            parent.wait()


def _cmdline(p) -> list[str]:
    try:
        return p.cmdline()
    except psutil.Error:
        return []


def _running(p) -> bool:
    try:
        return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
    except psutil.Error:
        return False


def test_sigkill_of_eval_leaves_no_worker(tmp_path):
    # killed once a row is in: the workers are past their start, running (or waiting for) a job
    rows = tmp_path / "ev" / "runs.jsonl"
    code = ("from encomp.evaluation.harness import run_grid; "
            f"run_grid(['urban'], ['straight-line'], list(range(40)), {str(tmp_path / 'ev')!r}, workers=2, "
            "max_time_s=1.0, write_logs=False, progress=False)")
    assert _workers_left_after_sigkill(code, ready=lambda: rows.exists() and rows.stat().st_size > 0) == []


def test_sigkill_of_dataset_collect_leaves_no_worker(tmp_path):
    # a world of 1800 s takes its worker about a minute: long enough to outlive the parent
    code = ("from encomp.evaluation.collect import CollectConfig, collect; "
            f"collect({str(tmp_path / 'raw')!r}, 2, cfg=CollectConfig(duration_s=1800.0), workers=2, progress=False)")
    assert _workers_left_after_sigkill(code) == []
