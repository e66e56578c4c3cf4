"""Speed figures of the localization stage (``encomp bench``).

* ``localization_ms``: one ``Localizer.update`` (fixed-lag iSAM2, odometry
  calibration states, covariance of the latest pose included) on the 200 m
  GPS drive (10 Hz odometry, 1 Hz GPS), median over the updates after step 1000.
* ``localization_scan_ms``: the same with a relative-pose factor every 1 s as the
  Navigator's scan matching adds (rows from the true poses,
  :func:`encomp.evaluation.drives.relative_from_truth`, the Navigator's sigmas).
* ``localization_plaza_ms``: the same on the CMU Plaza1 log (odometry + ranges to
  four beacons with range scale/offset), median over steps 1000–2000 (absent
  when gtsam's data file is missing).

The accuracy figures (ATE, dropout recovery) are ``encomp loc-eval``.
"""
from __future__ import annotations

import numpy as np

from encomp.evaluation.drives import gps_drive, relative_from_truth, run_gps_drive


def _drive_ms(reps: int, rng: np.random.Generator, scan: bool = False) -> float:
    d = gps_drive(rng, length_m=200.0)
    r = run_gps_drive(d, relative=relative_from_truth(d, 10, rng) if scan else None)
    return float(np.median(r.update_ms[1000:1000 + max(reps, 500)]))


def _plaza_ms(reps: int) -> float | None:
    from encomp.localization import load_plaza, plaza_path
    from encomp.localization.datasets import localize_plaza

    path = plaza_path("Plaza1")
    if path is None:
        return None
    run = localize_plaza(load_plaza(path), max_steps=1000 + max(reps, 1000))
    return float(np.median(run.update_ms[1000:]))


def run(reps: int, rng: np.random.Generator) -> dict[str, float]:
    out = {"localization_ms": _drive_ms(reps, rng), "localization_scan_ms": _drive_ms(reps, rng, scan=True)}
    p = _plaza_ms(reps)
    if p is not None:
        out["localization_plaza_ms"] = p
    return out
