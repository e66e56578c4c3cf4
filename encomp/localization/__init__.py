"""Localization stage: GTSAM iSAM2 Pose2 localizer, TUM I/O, ATE, Plaza dataset, ICP factors.

Imports only the core (geometry, errors, _validate, types); gtsam, scipy and open3d are
imported where used.
"""
from __future__ import annotations

from encomp.localization.datasets import PlazaData, load_plaza, plaza_path
from encomp.localization.isam import LocalizationEstimate, Localizer, LocalizerConfig, OdomCalibration, batch_smooth
from encomp.localization.scan_match import (IcpResult, ScanMatchConfig, above_local_ground, icp_pose2,
                                            keyframe_points, match_keyframes)
from encomp.localization.tracker import PoseTracker, PoseTrackerConfig
from encomp.localization.trajio import AteResult, associate, ate_rmse, read_tum, write_tum

__all__ = ["Localizer", "LocalizerConfig", "LocalizationEstimate", "OdomCalibration", "batch_smooth", "PlazaData", "load_plaza", "plaza_path",
           "IcpResult", "ScanMatchConfig", "above_local_ground", "icp_pose2", "keyframe_points",
           "match_keyframes", "PoseTracker", "PoseTrackerConfig", "AteResult", "associate", "ate_rmse", "read_tum", "write_tum"]
