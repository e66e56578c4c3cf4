"""Simulator figures: one full LiDAR scan and ground-truth line of sight, on ``urban``."""
from __future__ import annotations

import numpy as np

from encomp.bench import median_ms


def run(reps: int, rng: np.random.Generator) -> dict[str, float]:
    from encomp.geometry import Pose2
    from encomp.sim import Simulator, body_points, load_scenario

    sim = Simulator(load_scenario("urban"), seed=0)
    pose = Pose2(60.0, 60.0, 0.3)
    scan_ms = median_ms(lambda: sim.lidar.scan(sim.world, pose, rng), reps)
    # 8 threats × 5 body points per step (urban has 3 threats: tile eyes to 8)
    _, _, eye = sim.threat_states(0.0)
    eyes8 = np.resize(eye, (8, 3)) + rng.normal(0, 1.0, (8, 3)) * [1, 1, 0]
    body = body_points(pose, sim.ground_z(pose), sim.config.robot)
    los_ms = median_ms(lambda: sim.world.line_of_sight(eyes8, body), reps)
    return {"lidar_scan_ms": scan_ms, "los_truth_ms": los_ms, "lidar_rays": float(sim.lidar.config.n_rays)}
