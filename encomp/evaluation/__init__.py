"""Closed-loop evaluation against the simulator's ground truth (top layer).

* :mod:`~encomp.evaluation.metrics` — the paper's metrics from a run's true record
* :mod:`~encomp.evaluation.runner` — one closed-loop run of a policy, with its log
* :mod:`~encomp.evaluation.harness` — scenario × planner × seed grids, resumable JSONL,
  summaries with 95 % intervals, the paper-style Markdown table; local or Ray backend
"""
from encomp.evaluation.metrics import EvalConfig, RunMetrics, compute_metrics
from encomp.evaluation.runner import RunRecord, run_episode
from encomp.types import Action, Observation, Policy

__all__ = ["EvalConfig", "RunMetrics", "compute_metrics", "Action", "Observation", "Policy", "RunRecord", "run_episode"]
