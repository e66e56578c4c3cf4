"""The navigation pose: the localizer, LiDAR keyframe matching and a smooth pose for the map,
the planner and the controller (localization stage).

:class:`PoseTracker` feeds each :class:`~encomp.types.Observation` to the GTSAM
:class:`~encomp.localization.Localizer` (odometry, GPS, ICP between keyframes as
relative-pose factors) and keeps the *navigation pose*: odometry dead reckoning
(with the ICP yaw at keyframes) pulled towards the localizer's estimate.

The fixed-lag smoother's current pose jumps with each GPS fix (σ 2 m): on forest
seed 1 its yaw swung by 2–4° within 1–3 s while ICP's relative yaw was right to
0.25°, and every scan fused with it was smeared sideways (3° at 30 m is 1.6 m of
phantom obstacle). The map, the planner and the controller need a pose that is
smooth first and right on average second: high frequencies from odometry and ICP,
low frequencies from the localizer.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

from encomp import _validate as V
from encomp.errors import ConfigError
from encomp.geometry import Pose2, wrap_angle
from encomp.localization.isam import Localizer, LocalizerConfig
from encomp.localization.scan_match import ScanMatchConfig, keyframe_points, match_keyframes
from encomp.types import Observation

__all__ = ["PoseTrackerConfig", "PoseTracker"]


@dataclass(frozen=True)
class PoseTrackerConfig:
    """Settings of the navigation pose.

    Attributes:
        localization: the GTSAM localizer.
        scan_match_period_s: LiDAR keyframe matching (ICP against the last keyframe) every
            this many s; 0 disables it.
        scan_match: the keyframe matching (generalized ICP on the points above the local ground).
        scan_match_sigmas: relative-pose factor sigmas (x m, y m, yaw rad) of an accepted
            match. On the scenario route drives generalized ICP is off by 1.1–2.9 cm RMS in x
            and 0.02–0.06° in yaw per 1 m step and reads +0.4 to +0.7 % long; the sigmas sit
            at about the RMS error plus that bias.
        nav_pose_tau_s: time constants (xy s, yaw s) of the pull of the navigation pose
            towards the localizer's estimate; (0, 0) = the localizer's estimate as is.
    """

    localization: LocalizerConfig = field(default_factory=LocalizerConfig)
    scan_match_period_s: float = 1.0
    scan_match: ScanMatchConfig = field(default_factory=ScanMatchConfig)
    scan_match_sigmas: tuple[float, float, float] = (0.02, 0.02, 0.001)
    nav_pose_tau_s: tuple[float, float] = (10.0, 20.0)

    def __post_init__(self) -> None:
        V.check_fields(self, scan_match_period_s=V.non_negative)
        taus = tuple(self.nav_pose_tau_s)
        if len(taus) != 2 or not all(isinstance(t, (int, float)) and math.isfinite(t) and t >= 0 for t in taus):
            raise ConfigError(f"PoseTrackerConfig.nav_pose_tau_s must be two finite times >= 0 (s), "
                              f"got {self.nav_pose_tau_s!r}")
        sig = tuple(self.scan_match_sigmas)
        if len(sig) != 3 or not all(isinstance(s, (int, float)) and math.isfinite(s) and s > 0 for s in sig):
            raise ConfigError(f"PoseTrackerConfig.scan_match_sigmas must be three finite sigmas > 0 "
                              f"(x m, y m, yaw rad), got {self.scan_match_sigmas!r}")


class PoseTracker:
    """The navigation pose from a stream of observations.

    Call :meth:`reset` at the mission start, then :meth:`update` once per control cycle.
    :attr:`pose` is the navigation pose, :attr:`estimate` the localizer's own estimate.

    Args:
        config: the settings.
        on_error: ``(stage, exception)`` callback for a scan that could not be matched
            (the match is skipped; localization goes on without it).
    """

    def __init__(self, config: PoseTrackerConfig | None = None,
                 on_error: Callable[[str, Exception], None] | None = None):
        self.config = config or PoseTrackerConfig()
        self._on_error = on_error
        self.localizer: Localizer | None = None

    def reset(self, start: Pose2, dt_s: float) -> None:
        """Start a mission at ``start`` (world frame) with control period ``dt_s`` (s)."""
        self.localizer = Localizer(self.config.localization)
        self.localizer.initialize(0.0, start)
        self.pose = start
        self.estimate = start
        self._t = -math.inf
        self._dt_s = float(dt_s)
        self._keyframe = (-math.inf, -1, None, start)  # (t_s, pose index, sensor points, navigation pose)
        self.n_scan_matches = 0

    def update(self, obs: Observation) -> Pose2:
        """One cycle: odometry, a keyframe match when due, GPS, the localizer's update, and the
        navigation pose (returned). Raises what the localizer raises (a diverged solve)."""
        loc = self.localizer
        if obs.t_s > 0:
            loc.add_odometry(obs.t_s, obs.odom.delta)
        icp = None
        period = self.config.scan_match_period_s
        keyframe = obs.scan is not None and period > 0 and obs.t_s - self._keyframe[0] >= period - 1e-9
        if keyframe:
            icp = self._scan_match(obs)
        if obs.gps.available:
            loc.add_gps(obs.gps.xy_m, obs.gps.sigma_m)
        self.estimate = loc.update().pose
        self.pose = self._nav_pose(obs, self.estimate, icp)
        if keyframe:  # the keyframe's pose is this step's navigation pose
            self._keyframe = self._keyframe[:3] + (self.pose,)
        return self.pose

    def hold(self, pose: Pose2) -> None:
        """Take ``pose`` as the navigation pose (dead reckoning after a failed update)."""
        self.pose = pose

    def _nav_pose(self, obs: Observation, loc: Pose2, icp) -> Pose2:
        tau_xy, tau_yaw = self.config.nav_pose_tau_s
        if tau_xy <= 0 or obs.t_s <= 0 or not math.isfinite(self._t):
            self._t = obs.t_s
            return loc
        dt = max(0.0, obs.t_s - self._t)
        self._t = obs.t_s
        p = self.pose.compose(self._odom_delta(obs, dt))
        yaw = p.yaw_rad
        if icp is not None:
            kf_pose, delta = icp
            yaw = kf_pose.compose(delta).yaw_rad
        a_xy, a_yaw = min(1.0, dt / tau_xy), min(1.0, dt / max(tau_yaw, 1e-9))
        dyaw = float(wrap_angle(loc.yaw_rad - yaw))
        return Pose2(p.x_m + a_xy * (loc.x_m - p.x_m), p.y_m + a_xy * (loc.y_m - p.y_m), yaw + a_yaw * dyaw)

    def _odom_delta(self, obs: Observation, dt_s: float) -> Pose2:
        # corrected with the localizer's calibration estimate: raw, a yaw-rate scale error of a
        # few % (forest seed 13: 6 %) turns the dead-reckoned yaw by up to 3° between two 1 s
        # keyframes in a turn, and every scan fused meanwhile is smeared by it
        return self.localizer.calibration().apply(obs.odom.delta, dt_s)

    def _scan_match(self, obs: Observation):
        """ICP of this scan against the last keyframe, added as a relative-pose factor. GPS
        (σ 2 m) observes heading only through the track, so between fixes the heading drifts
        with the gyro bias (3–9° within 40 s on ``mixed``). Returns ``(keyframe pose, delta)``
        of an accepted match, else None."""
        cfg = self.config
        try:
            pts = keyframe_points(obs.scan.points_sensor, cfg.scan_match)
        except Exception as exc:  # a bad scan never stops localization
            self._error("scan_match", exc)
            return None
        loc = self.localizer
        k_now = loc.index
        t_prev, k_prev, pts_prev, pose_prev = self._keyframe
        self._keyframe = (obs.t_s, k_now, pts, self.pose)  # pose replaced after this step's update
        if pts_prev is None or k_prev < loc.first_live_index:
            return None
        # the odometry-propagated guess of the current pose in the keyframe's frame
        dt = obs.t_s - self._t if math.isfinite(self._t) else self._dt_s
        cur = self.pose.compose(self._odom_delta(obs, dt)) if obs.t_s > 0 else self.pose
        init = pose_prev.inverse().compose(cur)
        try:
            r = match_keyframes(pts, pts_prev, init, cfg.scan_match)
        except Exception as exc:  # a bad scan never stops localization
            self._error("scan_match", exc)
            return None
        if not r.accepted:
            return None
        loc.add_relative_pose(k_prev, k_now, (r.delta.x_m, r.delta.y_m, r.delta.yaw_rad), cfg.scan_match_sigmas)
        self.n_scan_matches += 1
        return pose_prev, r.delta

    def _error(self, stage: str, exc: Exception) -> None:
        if self._on_error is not None:
            self._on_error(stage, exc)
