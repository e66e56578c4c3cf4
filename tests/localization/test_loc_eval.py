"""The recovery-time definition of ``encomp loc-eval`` and its bad input."""
import math

import numpy as np

from encomp.evaluation.loc_eval import _recovery, yaw_errors_deg
from encomp.cli import main


def test_recovery_time_definition():
    t = np.arange(0.0, 60.0, 0.1)
    gap = np.where(t < 23.0, 3.0, 0.2)          # GPS returns at 20 s, error under 1 m from 23 s on
    assert math.isclose(_recovery(t, gap, 20.0, 1.0), 3.0, abs_tol=1e-9)
    gap2 = gap.copy()
    gap2[(t > 30.0) & (t < 31.0)] = 1.5          # a relapse within 10 s of 23 s: recovered only after it
    assert math.isclose(_recovery(t, gap2, 20.0, 1.0), 11.0, abs_tol=1e-9)
    assert _recovery(t, np.full_like(t, 0.5), 20.0, 1.0) == 0.0   # never left the bound
    assert math.isnan(_recovery(t, np.full_like(t, 2.0), 20.0, 1.0))


def test_loc_eval_rejects_bad_arguments(capsys):
    assert main(["loc-eval", "--seeds", "0"]) == 2
    assert "--seeds" in capsys.readouterr().err
    assert main(["loc-eval", "--recovery-bound", "-1"]) == 2
    assert "--recovery-bound" in capsys.readouterr().err


def test_yaw_errors_wrap_around_pi():
    est = np.array([[0.0, 0.0, math.radians(179.0)], [0.0, 0.0, 0.1], [0.0, 0.0, -3.0]])
    tru = np.array([[0.0, 0.0, math.radians(-179.0)], [0.0, 0.0, 0.1], [0.0, 0.0, -3.0 + math.radians(5.0)]])
    np.testing.assert_allclose(yaw_errors_deg(est, tru), [2.0, 0.0, 5.0], atol=1e-9)
