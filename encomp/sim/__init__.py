"""Simulator with ground truth (layer 2; a consumer of the core, never imported by
perception, ATAVE, planners or the critic).

* :func:`load_scenario` / :class:`Scenario` — scenario files (TOML), see :mod:`encomp.sim.scenario`
* :class:`World` — true 3-D geometry (Open3D ray casting) and ground-truth queries
* :class:`Lidar` — VLP-32C model
* :class:`Simulator` — robot, odometry, GPS, threats, exposure and detection at 10 Hz
* :func:`generate` — procedural urban / forest / mixed worlds for training data
"""
from encomp.sim.generate import generate
from encomp.sim.lidar import Lidar, LidarConfig, LidarScan
from encomp.sim.scenario import (COVER_KINDS, OBJECT_KINDS, ObjectSpec, Scenario, Terrain, ThreatSpec,
                                 load_scenario, parse_scenario, scenario_path)
from encomp.sim.simulator import (GpsFix, OdomReading, RobotConfig, SensorConfig, SimConfig, SimStep, Simulator,
                                  ThreatTruth, body_points, route_exposure)
from encomp.sim.world import World

__all__ = [
    "generate", "Lidar", "LidarConfig", "LidarScan", "COVER_KINDS", "OBJECT_KINDS", "ObjectSpec", "Scenario",
    "Terrain", "ThreatSpec", "load_scenario", "parse_scenario", "scenario_path", "GpsFix", "OdomReading",
    "RobotConfig", "SensorConfig", "SimConfig", "SimStep", "Simulator", "ThreatTruth", "body_points", "route_exposure", "World",
]
