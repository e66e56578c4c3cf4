"""Real robot datasets for localization checks.

CMU Plaza (Djugash et al., range-only SLAM), shipped in gtsam's package data as
``gtsam/Data/Plaza1_.mat`` / ``Plaza2_.mat``. Arrays (MATLAB file):

* ``DR``: odometry ``(time s, Δdistance m, Δheading rad)`` per step,
* ``GT``: ground truth ``(time s, x m, y m, heading rad)``,
* ``TD``: ranges ``(time s, sender id, beacon id, range m)``,
* ``TL``: beacons ``(id, x m, y m)``,
* ``DRp``: the dead-reckoned path (``GT``'s layout).
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from encomp.errors import InputError

__all__ = ["PlazaData", "PlazaRun", "plaza_path", "load_plaza", "localize_plaza"]


@dataclass(frozen=True)
class PlazaData:
    odom: np.ndarray      #: (N, 3) time s, Δdistance m, Δheading rad
    truth: np.ndarray     #: (N+1, 4) time s, x, y, heading
    ranges: np.ndarray    #: (R, 3) time s, beacon id, range m
    beacons: dict         #: id -> (x, y)
    dead_reckoning: np.ndarray  #: (N+1, 4) like truth


def plaza_path(name: str = "Plaza1") -> str | None:
    """Path of ``gtsam/Data/<name>_.mat`` in the installed gtsam package, or None if absent."""
    try:
        import gtsam
    except ImportError:
        return None
    p = os.path.join(os.path.dirname(gtsam.__file__), "Data", f"{name}_.mat")
    return p if os.path.exists(p) else None


def load_plaza(path: str | os.PathLike) -> PlazaData:
    """Read a CMU Plaza ``.mat`` file (scipy.io.loadmat; plain arrays, no pickles)."""
    from scipy.io import loadmat

    if not os.path.exists(path):
        raise FileNotFoundError(f"Plaza dataset not found: {path}")
    m = loadmat(path)
    for k in ("DR", "GT", "TD", "TL"):
        if k not in m:
            raise InputError(f"{path}: missing array '{k}'")
    td = np.asarray(m["TD"], dtype=np.float64)
    tl = np.asarray(m["TL"], dtype=np.float64)
    return PlazaData(
        odom=np.asarray(m["DR"], dtype=np.float64),
        truth=np.asarray(m["GT"], dtype=np.float64),
        ranges=td[:, [0, 2, 3]],
        beacons={int(r[0]): (float(r[1]), float(r[2])) for r in tl},
        dead_reckoning=np.asarray(m.get("DRp", m["GT"]), dtype=np.float64),
    )


@dataclass(frozen=True)
class PlazaRun:
    """Localizer output on a Plaza log: times ``(N+1,)``, online and smoothed poses ``(N+1, 3)``."""

    t_s: np.ndarray
    online: np.ndarray
    smoothed: np.ndarray
    truth: np.ndarray
    n_ranges: int
    update_ms: np.ndarray


def localize_plaza(data: PlazaData, config=None, *, use_ranges: bool = True, max_steps: int | None = None,
                   odom_sigmas: tuple[float, float, float] = (0.02, 0.005, 0.002)) -> PlazaRun:
    """Run :class:`~encomp.localization.isam.Localizer` over a Plaza log: odometry + beacon ranges.

    The first pose is initialised from the ground truth (as in gtsam's
    RangeISAMExample_plaza); each odometry step ``(Δd, Δθ)`` becomes the
    increment ``Pose2(Δd, 0, Δθ)``; each range is attached to the latest pose
    with a time at or before the range's time. One iSAM2 update per step.
    By default the shared range scale and offset are estimated online (the
    Plaza radio ranges read about 7 % long plus an offset); no ground truth
    beyond the first pose enters.
    """
    from encomp.localization.isam import Localizer, LocalizerConfig

    cfg = config if config is not None else LocalizerConfig(range_sigma_m=0.5, range_kernel="huber",
                                                            range_kernel_k=1.345, estimate_range_bias=True,
                                                            estimate_range_scale=True, compute_covariance=False,
                                                            estimate_odom_calibration=False,
                                                            range_calibration_count=150)
    loc = Localizer(cfg, beacons=data.beacons)
    gt = data.truth
    loc.initialize(gt[0, 0], gt[0, 1:4], sigmas=(0.1, 0.1, 0.05))
    n = len(data.odom) if max_steps is None else min(max_steps, len(data.odom))
    r = data.ranges
    ri = 0
    online = np.empty((n + 1, 3))
    online[0] = gt[0, 1:4]
    times = np.empty(n + 1)
    times[0] = gt[0, 0]
    ms = np.empty(n)
    nr = 0
    for k in range(n):
        t, dd, dth = data.odom[k]
        loc.add_odometry(t, (dd, 0.0, dth), sigmas=odom_sigmas)
        while ri < len(r) and r[ri, 0] <= t:
            if use_ranges and r[ri, 2] > 0 and int(r[ri, 1]) in data.beacons:
                loc.add_range(int(r[ri, 1]), float(r[ri, 2]))
                nr += 1
            ri += 1
        est = loc.update()
        online[k + 1] = est.pose.as_array()
        times[k + 1] = t
        ms[k] = est.update_ms
    _, smoothed = loc.trajectory()
    return PlazaRun(times, online, smoothed, gt[: n + 1, 1:4], nr, ms)
