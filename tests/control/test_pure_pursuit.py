"""pure_pursuit: the reference drives' path tracker."""
import math

import numpy as np
import pytest

from encomp.control.path import ReferencePath, pure_pursuit
from encomp.geometry import Pose2


def test_steers_toward_the_path_ahead_and_turns_in_place_when_facing_away():
    path = ReferencePath(np.array([[0.0, 0.0], [10.0, 0.0]]))
    v, w, s = pure_pursuit(path, Pose2(2.0, 0.0, 0.0), 1.0)
    assert (v, w) == (pytest.approx(1.0), pytest.approx(0.0)) and s == pytest.approx(2.0)
    v, w, _ = pure_pursuit(path, Pose2(2.0, 1.0, 0.0), 1.0, lookahead_m=1.5)  # left of the path: turn right
    # the goal point: the first path point (5 cm steps) 1.5 m from the robot, (3.15, 0)
    alpha, d = math.atan2(-1.0, 1.15), math.hypot(1.0, 1.15)
    assert v == 1.0 and w == pytest.approx(2.0 * math.sin(alpha) / d)
    v, w, _ = pure_pursuit(path, Pose2(2.0, 0.0, math.pi), 1.0)  # facing backwards: turn on the spot
    assert v == 0.0 and abs(w) == pytest.approx(1.5)


def test_progress_stays_monotone_on_a_path_that_doubles_back():
    out_and_back = ReferencePath(np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 0.0]]))
    _, _, s = pure_pursuit(out_and_back, Pose2(3.0, 0.0, math.pi), 1.0, s_min_m=16.0, window_m=2.0)
    assert s == pytest.approx(17.0)  # on the way back, not the first pass at s = 3
    _, _, s0 = pure_pursuit(out_and_back, Pose2(3.0, 0.0, 0.0), 1.0)
    assert s0 == pytest.approx(3.0)
