"""Simulator with ground truth (test-bench layer; a consumer of the core, never imported by
perception, ATAVE, planners or the critic).

* :func:`load_scenario` / :class:`Scenario` — scenario files (TOML), see :mod:`encomp.sim.scenario`;
  :func:`scenario_to_toml` / :func:`save_scenario` write one back (exact round trip)
* :class:`World` — true 3-D geometry (Open3D ray casting) and ground-truth queries
* :class:`Lidar` — VLP-32C model
* :class:`Simulator` — robot, odometry, GPS, threats, exposure and detection at 10 Hz
* :func:`generate` — procedural urban / forest / mixed worlds for training data
* :func:`generate_family` — the benchmark's scenario families, each world with a verified
  hidden route, and the dev / report splits (:data:`SPLITS`), see :mod:`encomp.sim.families`
"""
from encomp.sim.families import FAMILY_CONFIGS, FAMILY_NAMES, SPLITS, family_world, generate_family, world_name
from encomp.sim.generate import generate
from encomp.sim.lidar import Lidar, LidarConfig, LidarScan
from encomp.sim.scenario import (COVER_KINDS, OBJECT_KINDS, ObjectSpec, Scenario, Terrain, ThreatSpec,
                                 load_scenario, parse_scenario, parse_scenario_text, save_scenario, scenario_names,
                                 scenario_path, scenario_to_toml)
from encomp.sim.simulator import (GpsFix, OdomReading, RobotConfig, SensorConfig, SimConfig, SimStep, Simulator,
                                  ThreatTruth, body_points, route_exposure)
from encomp.sim.world import World

__all__ = [
    "generate", "generate_family", "family_world", "world_name", "FAMILY_CONFIGS", "FAMILY_NAMES", "SPLITS", "Lidar", "LidarConfig", "LidarScan", "COVER_KINDS", "OBJECT_KINDS", "ObjectSpec", "Scenario",
    "Terrain", "ThreatSpec", "load_scenario", "parse_scenario", "parse_scenario_text", "save_scenario",
    "scenario_names", "scenario_path", "scenario_to_toml", "GpsFix", "OdomReading",
    "RobotConfig", "SensorConfig", "SimConfig", "SimStep", "Simulator", "ThreatTruth", "body_points", "route_exposure", "World",
]
