"""The closed loop's parts (pipeline layer; robot side), composed by :class:`encomp.Navigator`
and :func:`encomp.plan`, and used on their own by data collection and the Gymnasium env:

* :class:`MapBuilder` — scans and detections → fused maps, threat belief, planning maps (τ, φ)
* :class:`ReplanPolicy` — when to plan again, hysteresis between paths, stuck detection
* :class:`Watchdog` — degrade and stop on stale sensing or planning, clear the map when stuck
* :mod:`~encomp.navigation.decide` — planner configuration, the gated critic, the supervised command

The navigation pose (localizer + keyframe matching) is :class:`encomp.localization.PoseTracker`.
"""
from encomp.navigation.decide import GatedCritic, control_inputs, goal_in_window, default_critic, planner_config_for, supervised_command
from encomp.navigation.maps import (MapBuilder, MapConfig, mission_fused_map, mission_window_m, registered_cloud, threat_layers,
                                    with_cover_attraction, with_geofence, with_predicted_unknown)
from encomp.navigation.replan import ReplanConfig, ReplanPolicy
from encomp.navigation.watchdog import Watchdog, WatchdogConfig

__all__ = ["MapBuilder", "MapConfig", "mission_fused_map", "mission_window_m", "registered_cloud", "threat_layers", "with_cover_attraction",
           "with_geofence", "with_predicted_unknown", "ReplanConfig", "ReplanPolicy", "Watchdog", "WatchdogConfig",
           "GatedCritic", "control_inputs", "goal_in_window", "default_critic", "planner_config_for", "supervised_command"]
