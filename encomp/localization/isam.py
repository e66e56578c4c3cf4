"""GTSAM iSAM2 localization on Pose2: odometry, GPS, beacon ranges, scan matching.

One pose variable ``x_k`` per odometry step. Factors:

* odometry: ``BetweenFactorPose2(x_{k-1}, x_k, Δ)`` with per-step sigmas,
* GPS: ``PoseTranslationPrior2D(x_k, xy)`` on the latest pose with a robust
  noise model (Cauchy by default, Huber available) so an outlier fix barely
  moves the estimate (the kernel width is ``gps_kernel_k · sqrt(σ² + σ_pos²)``:
  wider while the pose is uncertain, e.g. after a dropout); fixes farther than a gate from the predicted position
  (``max(gps_gate_m, gps_gate_sigmas · σ_pos)``) are not added at all and counted
  in ``n_gps_rejected`` (a fix 100 m off is rejected, not raised),
* ranges to known beacons: ``RangeFactor2D(x_k, b_id, r)`` with the beacon as
  a ``Point2`` variable pinned by a tight prior (robust Huber by default),
* relative poses between keyframes (e.g. from Open3D ICP scan matching,
  :func:`~encomp.localization.scan_match.icp_pose2`): ``BetweenFactorPose2``.

:meth:`Localizer.update` runs one iSAM2 update per control cycle and returns
the latest pose with its marginal covariance (x, y, yaw order, in the pose's
body frame as GTSAM defines it). When GPS drops out, odometry and any ranges
keep the estimate going and the covariance grows: nothing fails.

Known limitation (measured on the 9,657-step CMU Plaza1 log): with beacon
ranges the update time grows (median 2.3 ms, 18 ms over the last 1000 steps
under load) because the four pinned beacon variables connect to every pose and
sit in iSAM2's root clique. A Python ``CustomFactor`` on the pose alone with
the beacon fixed was slower still (over 400 s for the log). A C++ known-landmark
range factor, or marginalizing old poses (fixed-lag smoother), would bound it.
With odometry + GPS only the update stays at ~0.2–0.3 ms after 1000 steps.

Bad input raises :class:`~encomp.errors.InputError` naming the value: NaN or
infinite odometry / GPS / range, times going backwards, ranges ``<= 0``,
unknown beacon ids.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from encomp import _validate as V
from encomp.errors import ConfigError, InputError
from encomp.geometry import Pose2

__all__ = ["LocalizerConfig", "LocalizationEstimate", "Localizer"]


def _robust(kind: str, k: float, base):
    import gtsam

    if kind == "none":
        return base
    est = {"cauchy": gtsam.noiseModel.mEstimator.Cauchy, "huber": gtsam.noiseModel.mEstimator.Huber,
           "tukey": gtsam.noiseModel.mEstimator.Tukey}[kind].Create(k)
    return gtsam.noiseModel.Robust.Create(est, base)


_KERNELS = ("none", "cauchy", "huber", "tukey")


@dataclass(frozen=True)
class LocalizerConfig:
    """Noise models and iSAM2 settings.

    Attributes:
        prior_sigmas: x (m), y (m), yaw (rad) sigmas of the initial pose prior.
        odom_sigmas: default per-step odometry sigmas (dx, dy in m, dyaw in rad), body frame.
        gps_sigma_m: GPS position sigma per axis.
        gps_kernel, gps_kernel_k: robust kernel for GPS ("cauchy", "huber", "tukey", "none") and its width (in sigmas).
        gps_gate_m, gps_gate_sigmas: outlier gate (see module docstring).
        range_sigma_m, range_kernel, range_kernel_k: beacon range noise.
        beacon_sigma_m: prior sigma pinning known beacon positions.
        estimate_range_bias: estimate one constant range offset ``c`` shared by all
            beacons (``measured = true + c``; UWB/radio ranges carry one, the CMU
            Plaza ranges about +2.8 m) as a variable with prior ``0 ± range_bias_prior_sigma_m``.
        estimate_range_scale: additionally estimate a shared range scale ``a``
            (``measured = a · true + c``, prior ``1 ± range_scale_prior_sigma``). GTSAM has
            no built-in factor for it, so this uses a Python ``CustomFactor`` (slower).
        range_calibration_count: with ``estimate_range_scale``, after this many ranges the
            scale and offset estimates are frozen and later ranges enter as plain
            ``RangeFactor2D`` on the corrected range ``(r − c) / a`` (keeps updates O(1)).
        relinearize_threshold: iSAM2 relinearization threshold.
        compute_covariance: compute the marginal covariance of the latest pose each update.
        estimate_gyro_bias: estimate a constant yaw-rate bias of the odometry by feedback
            from the graph: every ``gyro_bias_every`` updates, the heading change the
            odometry reports over the last ``gyro_bias_window_s`` (ending ``window/4``
            back, where the smoother has settled) is compared with the graph's
            estimate of it; ``gyro_bias_gain`` times the difference per second is added
            to the bias, which is subtracted from later odometry (clipped to
            ``±gyro_bias_max_radps``). It only acts once absolute fixes (GPS or ranges)
            are in the window; dead reckoning leaves it unchanged.
        estimate_odom_scale: the same feedback for the odometry's distance scale, from
            the ratio of the window's chord length by odometry and by the graph
            (when the chord is over 5 m), clipped to ``1 ± odom_scale_max_error``.
    """

    prior_sigmas: tuple[float, float, float] = (0.5, 0.5, 0.1)
    odom_sigmas: tuple[float, float, float] = (0.02, 0.01, 0.005)
    gps_sigma_m: float = 2.0
    gps_kernel: str = "cauchy"
    gps_kernel_k: float = 3.0
    gps_gate_m: float = 25.0
    gps_gate_sigmas: float = 5.0
    range_sigma_m: float = 0.5
    range_kernel: str = "huber"
    range_kernel_k: float = 1.345
    beacon_sigma_m: float = 1e-3
    estimate_range_bias: bool = False
    estimate_range_scale: bool = False
    range_scale_prior_sigma: float = 0.2
    range_calibration_count: int = 400
    range_bias_prior_sigma_m: float = 5.0
    relinearize_threshold: float = 0.01
    compute_covariance: bool = True
    estimate_gyro_bias: bool = True
    gyro_bias_window_s: float = 30.0
    gyro_bias_every: int = 10
    gyro_bias_gain: float = 0.1
    gyro_bias_max_radps: float = 0.05
    estimate_odom_scale: bool = True
    odom_scale_max_error: float = 0.1

    def __post_init__(self) -> None:
        for name in ("prior_sigmas", "odom_sigmas"):
            val = getattr(self, name)
            if len(tuple(val)) != 3:
                raise ConfigError(f"LocalizerConfig.{name} must have 3 entries, got {val!r}")
            for v in val:
                V.positive("LocalizerConfig", name, v)
        V.check_fields(self, gps_sigma_m=V.positive, gps_kernel_k=V.positive, gps_gate_m=V.positive,
                       gps_gate_sigmas=V.positive, range_sigma_m=V.positive, range_kernel_k=V.positive,
                       beacon_sigma_m=V.positive, relinearize_threshold=V.positive,
                       range_bias_prior_sigma_m=V.positive, range_scale_prior_sigma=V.positive,
                       range_calibration_count=V.positive_int, gyro_bias_window_s=V.positive,
                       gyro_bias_every=V.positive_int, gyro_bias_gain=(V.in_range, 0.0, 1.0),
                       gyro_bias_max_radps=V.non_negative, odom_scale_max_error=(V.in_range, 0.0, 0.5))
        for name in ("gps_kernel", "range_kernel"):
            if getattr(self, name) not in _KERNELS:
                raise ConfigError(f"LocalizerConfig.{name} must be one of {_KERNELS}, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class LocalizationEstimate:
    """Latest estimate after an update.

    Attributes:
        t_s: time of the latest pose, s.
        index: its pose index ``k``.
        pose: estimated pose, world frame.
        covariance: ``(3, 3)`` marginal covariance (x, y, yaw; GTSAM's Pose2 tangent order),
            NaN-filled when ``compute_covariance`` is off.
        gps_used, gps_rejected, ranges_used: counts since the start.
        update_ms: wall time of this iSAM2 update (and covariance), ms.
    """

    t_s: float
    index: int
    pose: Pose2
    covariance: np.ndarray
    gps_used: int
    gps_rejected: int
    ranges_used: int
    update_ms: float

    @property
    def sigma_xy_m(self) -> float:
        """sqrt of the larger position variance, m (NaN without covariance)."""
        return float(math.sqrt(max(self.covariance[0, 0], self.covariance[1, 1])))


def _finite_array(name: str, value, n: int) -> np.ndarray:
    try:
        a = np.asarray(value.as_array() if hasattr(value, "as_array") else value, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise InputError(f"{name} must be {n} numbers, got {value!r}") from None
    if a.shape != (n,):
        raise InputError(f"{name} must have {n} entries, got {value!r}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be finite, got {a.tolist()}")
    return a


def _scaled_range_error(measured: float):
    """CustomFactor error ``a·‖t − b‖ + c − r`` on (Pose2 x, Point2 b, Vector2 [a, c])."""

    def err(this, values, H):
        keys = this.keys()
        pose = values.atPose2(keys[0])
        b = values.atPoint2(keys[1])
        ac = values.atVector(keys[2])
        t = np.array([pose.x(), pose.y()])
        diff = t - np.asarray(b)
        d = max(float(np.hypot(diff[0], diff[1])), 1e-9)
        u = diff / d
        if H is not None:
            R = np.asarray(pose.rotation().matrix())
            H[0] = np.array([[*(ac[0] * (u @ R)), 0.0]])
            H[1] = (-ac[0] * u).reshape(1, 2)
            H[2] = np.array([[d, 1.0]])
        return np.array([ac[0] * d + ac[1] - measured])

    return err


class Localizer:
    """Incremental Pose2 localizer on GTSAM iSAM2 (see module docstring).

    Args:
        config: noise models.
        beacons: known beacon positions, ``{id: (x_m, y_m)}`` world frame.
    """

    def __init__(self, config: LocalizerConfig = LocalizerConfig(), beacons: dict[int, tuple[float, float]] | None = None):
        import gtsam

        if not isinstance(config, LocalizerConfig):
            raise ConfigError(f"config must be a LocalizerConfig, got {type(config).__name__}")
        self._g = gtsam
        self.config = config
        p = gtsam.ISAM2Params()
        p.setRelinearizeThreshold(config.relinearize_threshold)
        p.relinearizeSkip = 1
        self._isam = gtsam.ISAM2(p)
        self._graph = gtsam.NonlinearFactorGraph()
        self._values = gtsam.Values()
        self._beacons: dict[int, np.ndarray] = {}
        self._beacon_added: set[int] = set()
        self._bias_added = False
        self._frozen_cal: tuple[float, float] | None = None
        for bid, xy in (beacons or {}).items():
            self._beacons[int(bid)] = _finite_array(f"beacons[{bid}]", xy, 2)
        self._times: list[float] = []
        self._k = -1
        self._pred = None  # gtsam.Pose2 prediction of the latest pose
        self._pred_cov_xy = 0.0  # crude variance growth since the last estimate (m^2), for the gate
        self._steps_since_est = 0
        self.gyro_bias_radps = 0.0
        self.odom_scale = 1.0
        self._odom_log: list[tuple[float, float, float, float]] = []  # raw (dx, dy, dyaw), dt per step
        self._abs_k: list[int] = []  # pose indices with an absolute fix (GPS / range)
        self._n_updates = 0
        self.gps_used = 0
        self.gps_rejected = 0
        self.ranges_used = 0
        c = config
        self._odom_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array(c.odom_sigmas, dtype=float))
        self._gps_noise = _robust(c.gps_kernel, c.gps_kernel_k,
                                  gtsam.noiseModel.Isotropic.Sigma(2, c.gps_sigma_m))
        self._range_noise = _robust(c.range_kernel, c.range_kernel_k,
                                    gtsam.noiseModel.Isotropic.Sigma(1, c.range_sigma_m))
        self._beacon_noise = gtsam.noiseModel.Isotropic.Sigma(2, c.beacon_sigma_m)

    # -- keys -------------------------------------------------------------------------
    def _x(self, k: int) -> int:
        return self._g.symbol("x", k)

    def _b(self, bid: int) -> int:
        return self._g.symbol("b", bid)

    @property
    def index(self) -> int:
        """Index of the latest pose (−1 before :meth:`initialize`)."""
        return self._k

    def _check_time(self, t_s: float, strict: bool) -> float:
        try:
            t = float(t_s)
        except (TypeError, ValueError):
            raise InputError(f"t_s must be a number, got {t_s!r}") from None
        if not math.isfinite(t):
            raise InputError(f"t_s must be finite, got {t_s!r}")
        if self._times:
            last = self._times[-1]
            if t < last or (strict and t == last):
                raise InputError(f"t_s must increase: got t_s={t!r} after {last!r}")
        return t

    # -- factors ----------------------------------------------------------------------
    def initialize(self, t_s: float, pose, sigmas: tuple[float, float, float] | None = None) -> None:
        """Start the graph at ``pose`` (``Pose2`` or ``(x, y, yaw)``) at time ``t_s``."""
        if self._k >= 0:
            raise InputError("Localizer.initialize called twice; make a new Localizer")
        g = self._g
        a = _finite_array("pose", pose, 3)
        t = self._check_time(t_s, strict=False)
        s = np.array(sigmas if sigmas is not None else self.config.prior_sigmas, dtype=float)
        if s.shape != (3,) or not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise InputError(f"sigmas must be 3 positive numbers, got {sigmas!r}")
        self._k = 0
        self._times.append(t)
        p0 = g.Pose2(a[0], a[1], a[2])
        self._graph.add(g.PriorFactorPose2(self._x(0), p0, g.noiseModel.Diagonal.Sigmas(s)))
        self._values.insert(self._x(0), p0)
        self._pred = p0
        self._pred_cov_xy = float(max(s[0], s[1]) ** 2)

    def _require_init(self) -> None:
        if self._k < 0:
            raise InputError("Localizer is not initialized: call initialize(t_s, pose) first")

    def add_odometry(self, t_s: float, delta, sigmas: tuple[float, float, float] | None = None) -> int:
        """Add pose ``k+1`` at ``t_s`` from the body-frame increment ``delta`` ``(dx, dy, dyaw)``; returns ``k+1``."""
        self._require_init()
        g = self._g
        d = _finite_array("odometry delta", delta, 3)
        t = self._check_time(t_s, strict=True)
        noise = self._odom_noise
        if sigmas is not None:
            s = _finite_array("odometry sigmas", sigmas, 3)
            if np.any(s <= 0):
                raise InputError(f"odometry sigmas must be > 0, got {s.tolist()}")
            noise = g.noiseModel.Diagonal.Sigmas(s)
            step_var = float(s[0] ** 2 + s[1] ** 2)
        else:
            step_var = float(self.config.odom_sigmas[0] ** 2 + self.config.odom_sigmas[1] ** 2)
        dt = t - self._times[-1]
        if self.config.estimate_gyro_bias or self.config.estimate_odom_scale:
            self._odom_log.append((d[0], d[1], d[2], dt))  # raw: re-corrected with the latest bias
            d = d.copy()
            d[2] -= self.gyro_bias_radps * dt
            d[:2] /= self.odom_scale
        dp = g.Pose2(d[0], d[1], d[2])
        k = self._k + 1
        self._graph.add(g.BetweenFactorPose2(self._x(self._k), self._x(k), dp, noise))
        self._pred = self._pred.compose(dp)
        self._values.insert(self._x(k), self._pred)
        # heading error accumulated since the last estimate turns into lateral error
        self._steps_since_est += 1
        self._pred_cov_xy += step_var + (abs(d[0]) * self.config.odom_sigmas[2] * self._steps_since_est) ** 2
        self._k = k
        self._times.append(t)
        return k

    def _pose_var_xy(self) -> float:
        return self._pred_cov_xy

    def add_gps(self, xy_m, sigma_m: float | None = None) -> bool:
        """GPS fix ``(x, y)`` (world frame, m) for the latest pose. Returns False when gated out."""
        self._require_init()
        g = self._g
        z = _finite_array("gps xy_m", xy_m, 2)
        pred = np.array([self._pred.x(), self._pred.y()])
        innov = float(np.hypot(*(z - pred)))
        sig = self.config.gps_sigma_m if sigma_m is None else V.positive("add_gps", "sigma_m", sigma_m)
        gate = max(self.config.gps_gate_m, self.config.gps_gate_sigmas * math.sqrt(sig ** 2 + self._pose_var_xy()))
        if innov > gate:
            self.gps_rejected += 1
            return False
        # kernel width grows with the pose uncertainty (Mahalanobis-style): after a
        # dropout the first fixes are far from the drifted estimate but not outliers
        k_eff = self.config.gps_kernel_k * math.sqrt(1.0 + self._pose_var_xy() / sig ** 2)
        noise = _robust(self.config.gps_kernel, k_eff, g.noiseModel.Isotropic.Sigma(2, sig))
        self._graph.add(g.PoseTranslationPrior2D(self._x(self._k), g.Point2(z[0], z[1]), noise))
        self.gps_used += 1
        self._abs_k.append(self._k)
        return True

    def add_range(self, beacon_id: int, range_m: float, sigma_m: float | None = None) -> None:
        """Range (m, > 0) from the latest pose to known beacon ``beacon_id``."""
        self._require_init()
        g = self._g
        if beacon_id not in self._beacons:
            raise InputError(f"beacon_id {beacon_id!r} is not a known beacon (known: {sorted(self._beacons)})")
        r = float(range_m) if isinstance(range_m, (int, float, np.floating, np.integer)) else float("nan")
        if not math.isfinite(r) or r <= 0:
            raise InputError(f"range_m must be a finite number > 0, got {range_m!r}")
        b = self._b(int(beacon_id))
        cfgc = self.config
        if (cfgc.estimate_range_bias or cfgc.estimate_range_scale) and not self._bias_added:
            c = self._g.symbol("c", 0)
            if cfgc.estimate_range_scale:
                self._graph.add(g.PriorFactorVector(c, np.array([1.0, 0.0]), g.noiseModel.Diagonal.Sigmas(
                    np.array([cfgc.range_scale_prior_sigma, cfgc.range_bias_prior_sigma_m]))))
                self._values.insert(c, np.array([1.0, 0.0]))
            else:
                self._graph.add(g.PriorFactorDouble(c, 0.0, g.noiseModel.Isotropic.Sigma(1, cfgc.range_bias_prior_sigma_m)))
                self._values.insert(c, 0.0)
            self._bias_added = True
        if beacon_id not in self._beacon_added:
            xy = self._beacons[beacon_id]
            self._graph.add(g.PriorFactorPoint2(b, g.Point2(xy[0], xy[1]), self._beacon_noise))
            self._values.insert(b, g.Point2(xy[0], xy[1]))
            self._beacon_added.add(beacon_id)
        noise = self._range_noise if sigma_m is None else _robust(
            self.config.range_kernel, self.config.range_kernel_k,
            g.noiseModel.Isotropic.Sigma(1, V.positive("add_range", "sigma_m", sigma_m)))
        if self.config.estimate_range_scale and self._frozen_cal is None \
                and self.ranges_used >= self.config.range_calibration_count:
            self._isam.update(self._graph, self._values)
            self._graph = g.NonlinearFactorGraph()
            self._values = g.Values()
            ac = self._isam.calculateEstimate().atVector(self._g.symbol("c", 0))
            self._frozen_cal = (float(ac[0]), float(ac[1]))
        if self._frozen_cal is not None:
            a, c0 = self._frozen_cal
            sig = (self.config.range_sigma_m if sigma_m is None else float(sigma_m)) / max(a, 1e-6)
            self._graph.add(g.RangeFactor2D(self._x(self._k), b, (r - c0) / a, _robust(
                self.config.range_kernel, self.config.range_kernel_k, g.noiseModel.Isotropic.Sigma(1, sig))))
        elif self.config.estimate_range_scale:
            self._graph.add(g.CustomFactor(noise, [self._x(self._k), b, self._g.symbol("c", 0)],
                                           _scaled_range_error(r)))
        elif self.config.estimate_range_bias:
            self._graph.add(g.RangeFactorWithTransformBias2D(self._x(self._k), b, self._g.symbol("c", 0), r, noise,
                                                             g.Pose2()))
        else:
            self._graph.add(g.RangeFactor2D(self._x(self._k), b, r, noise))
        self.ranges_used += 1
        if not self._abs_k or self._abs_k[-1] != self._k:
            self._abs_k.append(self._k)

    def add_relative_pose(self, i: int, j: int, delta, sigmas: tuple[float, float, float]) -> None:
        """A relative-pose factor between existing poses ``i`` and ``j`` (e.g. ICP scan matching)."""
        self._require_init()
        g = self._g
        for name, v in (("i", i), ("j", j)):
            if not isinstance(v, (int, np.integer)) or not 0 <= v <= self._k:
                raise InputError(f"{name} must be an existing pose index in [0, {self._k}], got {v!r}")
        d = _finite_array("relative pose delta", delta, 3)
        s = _finite_array("relative pose sigmas", sigmas, 3)
        if np.any(s <= 0):
            raise InputError(f"relative pose sigmas must be > 0, got {s.tolist()}")
        self._graph.add(g.BetweenFactorPose2(self._x(int(i)), self._x(int(j)), g.Pose2(*d),
                                             g.noiseModel.Diagonal.Sigmas(s)))

    # -- solve ------------------------------------------------------------------------
    def update(self, iterations: int = 1) -> LocalizationEstimate:
        """iSAM2 update with the factors added since the last call; the latest pose and covariance.

        iSAM2 does one Gauss-Newton step per update; ``iterations > 1`` adds
        steps without new factors (useful after a large correction).
        """
        self._require_init()
        t0 = time.perf_counter()
        self._isam.update(self._graph, self._values)
        for _ in range(max(0, int(iterations) - 1)):
            self._isam.update()
        self._graph = self._g.NonlinearFactorGraph()
        self._values = self._g.Values()
        key = self._x(self._k)
        est = self._isam.calculateEstimatePose2(key)
        if self.config.compute_covariance:
            cov = np.asarray(self._isam.marginalCovariance(key))
            self._pred_cov_xy = float(max(cov[0, 0], cov[1, 1]))
        else:
            cov = np.full((3, 3), np.nan)
        self._pred = est
        self._steps_since_est = 0
        self._n_updates += 1
        if (self.config.estimate_gyro_bias or self.config.estimate_odom_scale) \
                and self._n_updates % self.config.gyro_bias_every == 0:
            self._update_gyro_bias()
        ms = (time.perf_counter() - t0) * 1e3
        return LocalizationEstimate(self._times[-1], self._k, Pose2(est.x(), est.y(), est.theta()), cov,
                                    self.gps_used, self.gps_rejected, self.ranges_used, ms)

    def _update_gyro_bias(self) -> None:
        c = self.config
        g = self._g
        n_odom = len(self._odom_log)  # == self._k (one entry per odometry step)
        if n_odom < 20:
            return
        dt_med = float(np.median([e[3] for e in self._odom_log[-20:]]))
        w = int(round(c.gyro_bias_window_s / max(dt_med, 1e-6)))
        lag = w // 4
        k1 = self._k - lag
        k0 = k1 - w
        if k0 < 0:
            return
        # need absolute information inside the window, else the graph just follows odometry
        n_abs = sum(1 for k in self._abs_k[-(w + lag + 1):] if k0 <= k <= k1)
        if n_abs < 5:
            return
        d_meas = g.Pose2()
        b0, s0 = self.gyro_bias_radps, self.odom_scale
        for dx, dy, dth, dt in self._odom_log[k0:k1]:
            d_meas = d_meas.compose(g.Pose2(dx / s0, dy / s0, dth - b0 * dt))
        p0 = self._isam.calculateEstimatePose2(self._x(k0))
        p1 = self._isam.calculateEstimatePose2(self._x(k1))
        d_est = p0.between(p1)
        resid = math.remainder(d_meas.theta() - d_est.theta(), 2 * math.pi)
        span = self._times[k1] - self._times[k0]
        if c.estimate_gyro_bias:
            b = self.gyro_bias_radps + c.gyro_bias_gain * resid / max(span, 1e-6)
            self.gyro_bias_radps = float(np.clip(b, -c.gyro_bias_max_radps, c.gyro_bias_max_radps))
        chord_meas = math.hypot(d_meas.x(), d_meas.y())
        chord_est = math.hypot(d_est.x(), d_est.y())
        if c.estimate_odom_scale and chord_est > 5.0:
            sc = self.odom_scale * (1.0 + c.gyro_bias_gain * (chord_meas / chord_est - 1.0))
            self.odom_scale = float(np.clip(sc, 1.0 - c.odom_scale_max_error, 1.0 + c.odom_scale_max_error))
        if len(self._abs_k) > 4 * (w + lag):
            del self._abs_k[: len(self._abs_k) - 2 * (w + lag)]

    def range_bias_m(self) -> float:
        """Current estimate of the shared range offset (0 when not estimated)."""
        if not self._bias_added:
            return 0.0
        vals = self._isam.calculateEstimate()
        if self.config.estimate_range_scale:
            return float(vals.atVector(self._g.symbol("c", 0))[1])
        return float(vals.atDouble(self._g.symbol("c", 0)))

    def range_scale(self) -> float:
        """Current estimate of the shared range scale (1 when not estimated)."""
        if not (self._bias_added and self.config.estimate_range_scale):
            return 1.0
        return float(self._isam.calculateEstimate().atVector(self._g.symbol("c", 0))[0])

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """Smoothed estimate of every pose so far: ``(t_s (K,), poses (K, 3))``."""
        self._require_init()
        vals = self._isam.calculateEstimate()
        poses = np.empty((self._k + 1, 3))
        for k in range(self._k + 1):
            p = vals.atPose2(self._x(k))
            poses[k] = (p.x(), p.y(), p.theta())
        return np.array(self._times), poses
