"""Control stage: CasADi MPC with threat-dependent velocity limits, DWA safety layer, supervisor.

Typical cycle::

    from encomp.control import SafetySupervisor, threat_level, obstacle_density, obstacle_points
    sup = SafetySupervisor()
    t = threat_level(phi, grid, pose, path_xy_m=path)
    d = obstacle_density(height, grid, pose)
    dec = sup.step(pose, path, threat=t, density=d, current_command=u,
                   obstacles_xy_m=obstacle_points(height, grid, pose))
    u = dec.command

Imports only the core (grid, maps, geometry, errors, _validate).
"""
from __future__ import annotations

from encomp.control.dwa import DwaConfig, DwaResult, DwaStatus, dwa_command
from encomp.control.limits import (VelocityLimitConfig, VelocityLimits, f_omega, f_v, obstacle_density,
                                   obstacle_points, threat_level, velocity_limits)
from encomp.control.mpc import MpcConfig, MpcController, MpcResult, MpcStatus
from encomp.control.path import ReferencePath, unicycle_rollout, unicycle_step
from encomp.control.supervisor import ControlDecision, SafetySupervisor, SupervisorConfig, prediction_collides

__all__ = [
    "DwaConfig", "DwaResult", "DwaStatus", "dwa_command",
    "VelocityLimitConfig", "VelocityLimits", "f_v", "f_omega", "velocity_limits",
    "threat_level", "obstacle_density", "obstacle_points",
    "MpcConfig", "MpcController", "MpcResult", "MpcStatus",
    "ReferencePath", "unicycle_step", "unicycle_rollout",
    "ControlDecision", "SafetySupervisor", "SupervisorConfig", "prediction_collides",
]
