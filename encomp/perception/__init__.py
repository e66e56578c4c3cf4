"""Perception (stage layer): LiDAR clouds to height, cover, shelter, goal and
traversability maps, fused over time (paper: "Finding Cover", "Generating Cover /
Height / Goal Maps"). Imports only the core; never the simulator.

Each step's numba kernels live in the module of its algorithm: ``ground`` (ground surface),
``clusters`` (clusters, cover decision), ``overhang`` (ground seen under cover), ``columns``
(trunks as fitted discs), ``round_objects`` (bushes completed from their arc), ``layers``
(per-cell statistics and map layers); ``pipeline`` runs one scan through them and ``fusion``
fuses scans.

Typical use::

    from encomp.perception import FusedMap, critic_stack
    fused = FusedMap(size_m=100, resolution_m=0.5)
    fused.update(scan_points_world, pose)
    mm = fused.to_multimap(goal_xy_m=(40, 10))
    state = critic_stack(mm, pose)            # (C, 64, 64) float32
"""
from encomp.perception.cloud import CleanCloud, clean_points, read_point_cloud
from encomp.perception.clusters import ClusterStats, Clusters, cluster_points, cluster_stats, cover_mask
from encomp.perception.config import (ClusterConfig, CoverConfig, GroundConfig, PerceptionConfig,
                                      TraversabilityConfig, config_with)
from encomp.perception.fusion import CRITIC_LAYERS, FusedMap, critic_stack, crop_layer, robot_crop
from encomp.perception.ground import GroundResult, segment_ground
from encomp.perception.layers import CellStats, build_layers, goal_layers, shelter, traversability
from encomp.perception.pipeline import maps_from_points, process_scan, scan_stats
from encomp.perception.scan import ScanResult

__all__ = [
    "CleanCloud", "clean_points", "read_point_cloud",
    "ClusterStats", "Clusters", "cluster_points", "cluster_stats", "cover_mask",
    "ClusterConfig", "CoverConfig", "GroundConfig", "PerceptionConfig", "TraversabilityConfig", "config_with",
    "CRITIC_LAYERS", "FusedMap", "critic_stack", "crop_layer", "robot_crop",
    "GroundResult", "segment_ground",
    "CellStats", "build_layers", "goal_layers", "shelter", "traversability",
    "ScanResult", "maps_from_points", "process_scan", "scan_stats",
]
