"""GTSAM iSAM2 localization on Pose2: odometry, GPS, beacon ranges, scan matching.

One pose variable ``x_k`` per odometry step. Factors:

* odometry: with ``estimate_odom_calibration`` (default) the calibrated odometry
  factor below on ``(x_{k-1}, x_k, q_j)``, else ``BetweenFactorPose2(x_{k-1}, x_k, Δ)``;
  per-step sigmas either way,
* GPS: ``PoseTranslationPrior2D(x_k, xy)`` on the latest pose with a robust
  noise model (Huber by default; Cauchy, Tukey available) so an outlier fix barely
  moves the estimate. The kernel width is ``GPS_KERNEL_K · sqrt(σ² + σ_pos²)`` (m),
  ``σ_pos²`` the predicted position variance (last marginal plus odometry growth):
  wide while the pose is uncertain, so after a dropout the first fixes, far from
  the drifted estimate but not outliers, get their full Kalman weight and
  recovery takes a few fixes instead of tens of seconds. Fixes farther than a
  gate from the predicted position (``max(GPS_GATE_M, GPS_GATE_SIGMAS ·
  sqrt(σ² + σ_pos²))``) are not added at all and counted in ``gps_rejected``
  (a fix 100 m off is rejected, not raised),
* ranges to known beacons: ``RangeFactor2D(x_k, b_id, r)`` with the beacon as
  a ``Point2`` variable pinned by a tight prior (robust Huber by default),
* relative poses between keyframes (e.g. from Open3D ICP scan matching,
  :func:`~encomp.localization.scan_match.icp_pose2`): ``BetweenFactorPose2``, with an
  optional robust kernel (``relative_kernel``; default none, the plain Gaussian).

:meth:`Localizer.update` runs one iSAM2 update per control cycle and returns
the latest pose with its marginal covariance (x, y, yaw order, in the pose's
body frame as GTSAM defines it). When GPS drops out, odometry and any ranges
keep the estimate going and the covariance grows: nothing fails.

Odometry calibration as states: real wheel odometry + gyro carries a distance
scale error, a yaw-rate scale error and a yaw-rate bias. With
``estimate_odom_calibration`` (default) the graph holds a calibration vector
``c = (a, g, b)`` and the odometry factor compares the pose change with the
corrected increment ``(dx·(1+a), dy·(1+a), dθ·(1+g) − b·dt)`` (a small Python
``CustomFactor``; analytic Jacobians). ``c`` is a slow random walk: a new
variable every ``CALIBRATION_SEGMENT_S`` joined to the previous one by a
between factor (``calibration_walk_sigmas`` per √s), prior
``0 ± calibration_prior_sigmas``. Later odometry is pre-corrected with the latest
estimate for the initial guess, so dead reckoning through a GPS dropout uses the
learned calibration.

Bounded update cost: the graph lives in GTSAM's ``IncrementalFixedLagSmoother``
(iSAM2 inside): poses older than ``smoother_lag_s`` are marginalized into a
linear prior on the rest (no information is thrown away, it is frozen at its
linearization point). Known beacons, the range bias/scale and the current
calibration variable are re-stamped every update so they stay in the window.
:meth:`Localizer.trajectory` returns each pose's estimate from just before it
was marginalized (smoothed over ``smoother_lag_s``), the window's current
estimate for the rest. ``smoother_lag_s = inf`` keeps every pose (plain iSAM2;
cost grows with the log). A failed update (GTSAM's indeterminate-system error,
which fixed-lag marginalization can raise on ill-conditioned windows) does not
raise: the smoother restarts from the latest estimate with its covariance
inflated (2 × the σ of the last regular update, plus the odometry growth since;
restarts in a row do not compound) and ``n_resets`` counts them. Very stiff
relative-pose factors (σ ≈ 1e-4 m / 1e-5 rad, e.g. "robot at rest" constraints)
make every update of GTSAM 4.3's fixed-lag smoother fail this way: keep such sigmas
at millimetres / 0.1 mrad or above.

Measured (``encomp loc-eval --scan-match``, medians over seeds 0–9 [10–19], under load):
open-world GPS + odometry drive: online ATE 0.60 m [0.58] (max 0.92 [0.68]), yaw
error median 2.3° [2.2], p95 7.1° [8.2]; full-batch smoothing of the same factors
(``ate_batch_m``, offline) 0.34 m [0.29]. The online figure is at the information
bound of these sensors, not an estimator defect: with the noise model set to the
simulator's (``loc-eval --sim-noise``: odometry σ per step 2 mm / 1 mrad, calibration
prior 2 %, 2 %, 0.005 rad/s, Gaussian GPS) the localizer's own covariance predicts
an online RMS error of 0.63 m on every seed (``ate_online_predicted_m``; it is the
posterior, i.e. the Bayesian bound for a matched model) and gets 0.61 m [0.56]; the
same with no fixed lag (plain iSAM2 over the whole drive), 3 Gauss-Newton steps per
fix, or a 10× tighter relinearization threshold: within 0.02 m. What costs it is the
unknown heading calibration: given the simulator's true yaw-rate scale and gyro bias
the filter gets 0.41 m (all three: 0.39; the distance scale alone: 0.58), and GPS
at σ 2 m, 1 Hz reveals a heading error only slowly (1° at 1 m/s is 1.7 cm/s of
lateral drift). Measured GPS + odometry residuals match the simulator's model (white,
σ as above). 60 s dropout: peak 1.1 m [1.3], under 1 m for good within 1.2 s [0.0] of
GPS returning (max 19 s [26 s]: seeds whose error hovers near 1 m after the
return; back under the seed's own no-dropout 95th-percentile error within 2.5 s
on every seed). Courtyard drive with LiDAR scan matching every 1 s (relative-pose
factors): online ATE 0.33 m [0.32] (0.57 [0.54] on the same data without them),
yaw median 0.66° [0.74], p95 1.9° [2.3], dropout peak 0.50 m [0.38], recovery 0 s
on every seed. ``update``: 0.17 ms median after step 1000 without, 1.2 ms with the
scan factors (relinearizing every 10th update: 0.35 ms, same accuracy); Plaza1 full log
online ATE 0.58 m. As the Navigator runs it (:class:`~encomp.localization.PoseTracker`,
default configuration; ``loc-eval --scenarios all``, seeds 0–9) on a 230 m
out-and-back drive of each scenario's reference route: online ATE 0.51 / 0.58 / 0.52 m
(urban / forest / mixed; max 0.71 / 0.78 / 0.84), dropout recovery median 0 s (max
10.9 / 9 / 25 s); GPS + odometry only 0.72 / 0.70 / 0.63 m, Bayesian bound 0.72 m
(:mod:`encomp.evaluation.loc_scenarios`).

Bad input raises :class:`~encomp.errors.InputError` naming the value: NaN or
infinite odometry / GPS / range, times going backwards, ranges ``<= 0``,
unknown beacon ids.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from encomp import _validate as V
from encomp.errors import ConfigError, InputError
from encomp.geometry import Pose2

__all__ = ["LocalizerConfig", "LocalizationEstimate", "Localizer", "OdomCalibration", "batch_smooth"]


def _robust(kind: str, k: float, base):
    import gtsam

    if kind == "none":
        return base
    est = {"cauchy": gtsam.noiseModel.mEstimator.Cauchy, "huber": gtsam.noiseModel.mEstimator.Huber,
           "tukey": gtsam.noiseModel.mEstimator.Tukey}[kind].Create(k)
    return gtsam.noiseModel.Robust.Create(est, base)


_KERNELS = ("none", "cauchy", "huber", "tukey")

#: width of the GPS kernel in sigmas of ``sqrt(σ² + σ_pos²)``: fixes within about two sigmas of
#: the prediction weigh as Gaussian ones, farther ones pull less
GPS_KERNEL_K = 2.0
#: GPS fixes farther than ``max(GPS_GATE_M, GPS_GATE_SIGMAS · sqrt(σ² + σ_pos²))`` from the
#: prediction are not added (a fix 100 m off is rejected): five sigmas is no longer noise, and
#: fixes within 25 m are kept whatever the covariance says (the kernel weighs them)
GPS_GATE_M = 25.0
GPS_GATE_SIGMAS = 5.0
#: iSAM2's relinearization threshold
RELINEARIZE_THRESHOLD = 0.01
#: iSAM2 relinearizes every this many updates. 10 measured the same accuracy as 1 on the
#: loc-eval drives (Plaza1 0.51 vs 0.58 m) and cuts the update with scan-matching factors from
#: 1.07 to 0.33 ms, but it changes the Navigator's closed loop (a little worse in the first
#: seconds of the golden urban run), so it stays 1
RELINEARIZE_SKIP = 1
#: one odometry calibration variable per this many seconds: the calibration drifts slowly (a
#: random walk of ``calibration_walk_sigmas`` per √s), and each variable costs a state
CALIBRATION_SEGMENT_S = 10.0


@dataclass(frozen=True)
class LocalizerConfig:
    """Noise models and iSAM2 settings.

    Attributes:
        prior_sigmas: x (m), y (m), yaw (rad) sigmas of the initial pose prior.
        odom_sigmas: default per-step odometry sigmas (dx, dy in m, dyaw in rad), body frame.
        gps_sigma_m: GPS position sigma per axis.
        gps_kernel: robust kernel for GPS ("cauchy", "huber", "tukey", "none"; width ``GPS_KERNEL_K``).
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
        compute_covariance: compute the marginal covariance of the latest pose each update.
        smoother_lag_s: fixed-lag window, s (``math.inf``: keep every pose).
        estimate_odom_calibration: estimate the odometry calibration ``(a, g, b)``
            (distance scale, yaw-rate scale, yaw-rate bias in rad/s) as states (see module docstring).
        calibration_prior_sigmas: prior sigmas of ``(a, g, b)`` around 0 (a few percent
            scale, about 0.5 °/s bias: a wheeled robot with a MEMS gyro).
        calibration_walk_sigmas: random-walk sigmas of ``(a, g, b)`` per √s.
        relative_kernel, relative_kernel_k: robust kernel of the relative-pose (scan-matching)
            factors ("none" default: a plain Gaussian; "huber", "cauchy", "tukey") and its width
            in sigmas of the whitened error. With tight sigmas from the measured ICP accuracy
            (``encomp loc-eval --scenarios``) a kernel keeps a wrong ICP match from pulling the
            trajectory.

    Raises:
        ConfigError: a field out of range or an unknown kernel (names the field and the value).
    """

    prior_sigmas: tuple[float, float, float] = (0.5, 0.5, 0.1)
    odom_sigmas: tuple[float, float, float] = (0.004, 0.002, 0.0015)
    gps_sigma_m: float = 2.0
    gps_kernel: str = "huber"
    range_sigma_m: float = 0.5
    range_kernel: str = "huber"
    range_kernel_k: float = 1.345
    beacon_sigma_m: float = 1e-3
    estimate_range_bias: bool = False
    estimate_range_scale: bool = False
    range_scale_prior_sigma: float = 0.2
    range_calibration_count: int = 400
    range_bias_prior_sigma_m: float = 5.0
    compute_covariance: bool = True
    smoother_lag_s: float = 3.0
    estimate_odom_calibration: bool = True
    calibration_prior_sigmas: tuple[float, float, float] = (0.03, 0.03, 0.01)
    calibration_walk_sigmas: tuple[float, float, float] = (1e-4, 1e-4, 1e-5)
    relative_kernel: str = "none"
    relative_kernel_k: float = 1.345

    def __post_init__(self) -> None:
        for name in ("prior_sigmas", "odom_sigmas", "calibration_prior_sigmas", "calibration_walk_sigmas"):
            val = getattr(self, name)
            if len(tuple(val)) != 3:
                raise ConfigError(f"LocalizerConfig.{name} must have 3 entries, got {val!r}")
            for v in val:
                V.positive("LocalizerConfig", name, v)
        V.check_fields(self, gps_sigma_m=V.positive, range_sigma_m=V.positive, range_kernel_k=V.positive,
                       beacon_sigma_m=V.positive, range_bias_prior_sigma_m=V.positive,
                       range_scale_prior_sigma=V.positive, range_calibration_count=V.positive_int,
                       relative_kernel_k=V.positive)
        lag = self.smoother_lag_s
        if not isinstance(lag, (int, float)) or math.isnan(lag) or lag <= 0:
            raise ConfigError(f"LocalizerConfig.smoother_lag_s must be > 0 (math.inf allowed), got {lag!r}")
        for name in ("gps_kernel", "range_kernel", "relative_kernel"):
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
        n_resets: smoother restarts after failed updates since the start (see module docstring).
    """

    t_s: float
    index: int
    pose: Pose2
    covariance: np.ndarray
    gps_used: int
    gps_rejected: int
    ranges_used: int
    update_ms: float
    n_resets: int = 0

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


def _calibrated_odometry_error(delta: np.ndarray, dt: float):
    """CustomFactor error on (Pose2 x_i, Pose2 x_j, Vector3 c = [a, g, b]).

    ``[R_iᵀ(t_j − t_i) − (1+a)(dx, dy), wrap(θ_j − θ_i − (dθ(1+g) − b·dt))]``: the
    body-frame displacement and heading change against the corrected increment.
    Jacobians are w.r.t. GTSAM's Pose2 tangent (x, y, θ in the body frame, first order).
    """
    dx, dy, dth = float(delta[0]), float(delta[1]), float(delta[2])
    h3 = np.array([[-dx, 0.0, 0.0], [-dy, 0.0, 0.0], [0.0, -dth, dt]])

    def err(this, values, H):
        keys = this.keys()
        p1 = values.atPose2(keys[0])
        p2 = values.atPose2(keys[1])
        c = values.atVector(keys[2])
        th1 = p1.theta()
        c1, s1 = math.cos(th1), math.sin(th1)
        tx, ty = p2.x() - p1.x(), p2.y() - p1.y()
        vx, vy = c1 * tx + s1 * ty, -s1 * tx + c1 * ty
        sc = 1.0 + c[0]
        dti = math.remainder(p2.theta() - th1, 2 * math.pi)
        e = np.array([vx - dx * sc, vy - dy * sc, math.remainder(dti - (dth * (1.0 + c[1]) - c[2] * dt), 2 * math.pi)])
        if H is not None:
            cr, sr = math.cos(dti), math.sin(dti)
            H[0] = np.array([[-1.0, 0.0, vy], [0.0, -1.0, -vx], [0.0, 0.0, -1.0]])
            H[1] = np.array([[cr, -sr, 0.0], [sr, cr, 0.0], [0.0, 0.0, 1.0]])
            H[2] = h3
        return e

    return err


@dataclass(frozen=True)
class OdomCalibration:
    """Current odometry calibration estimate: true increment ≈ ``(dx·(1+a), dy·(1+a), dθ·(1+g) − b·dt)``.

    Attributes:
        distance_scale: ``1 + a`` (true distance / odometry distance).
        yaw_scale: ``1 + g``.
        yaw_bias_radps: ``b``, rad/s (odometry reads ``b`` too much turn per second, before scaling).
    """

    distance_scale: float
    yaw_scale: float
    yaw_bias_radps: float

    def apply(self, delta, dt_s: float) -> Pose2:
        """The corrected body-frame increment of the raw odometry ``delta`` (Pose2 or
        ``(dx, dy, dyaw)``, m, rad) over ``dt_s`` seconds: ``(dx·(1+a), dy·(1+a), dθ·(1+g) − b·dt)``."""
        d = delta.as_array() if isinstance(delta, Pose2) else np.asarray(delta, dtype=float)
        return Pose2(float(d[0]) * self.distance_scale, float(d[1]) * self.distance_scale,
                     float(d[2]) * self.yaw_scale - self.yaw_bias_radps * float(dt_s))


class Localizer:
    """Incremental Pose2 localizer on GTSAM's fixed-lag iSAM2 (see module docstring).

    Args:
        config: noise models and smoother settings.
        beacons: known beacon positions, ``{id: (x_m, y_m)}`` world frame.
    """

    def __init__(self, config: LocalizerConfig = LocalizerConfig(), beacons: dict[int, tuple[float, float]] | None = None):
        import gtsam

        if not isinstance(config, LocalizerConfig):
            raise ConfigError(f"config must be a LocalizerConfig, got {type(config).__name__}")
        self._g = gtsam
        self.config = config
        self._beacons: dict[int, np.ndarray] = {}
        for bid, xy in (beacons or {}).items():
            self._beacons[int(bid)] = _finite_array(f"beacons[{bid}]", xy, 2)
        self._smoother = self._new_smoother()
        self._graph = gtsam.NonlinearFactorGraph()
        self._values = gtsam.Values()
        self._stamps: dict[int, float] = {}
        self._persistent: set[int] = set()  # keys re-stamped every update (never marginalized)
        self._beacon_added: set[int] = set()
        self._bias_added = False
        self._frozen_cal: tuple[float, float] | None = None
        self._times: list[float] = []
        self._k = -1
        self._pred = None  # gtsam.Pose2 prediction of the latest pose
        self._pred_cov_xy = 0.0  # crude variance growth since the last estimate (m^2), for the gate
        self._last_cov = np.full((3, 3), np.nan)
        self._steps_since_est = 0
        self._cal = np.zeros(3)  # (a, g, b) estimate
        self._cal_j = -1  # current calibration segment
        self._smoothed: list[np.ndarray] = []  # estimates of marginalized poses, index order
        self._first_live = 0  # poses below this index have been marginalized
        self.n_resets = 0
        self.gps_used = 0
        self.gps_rejected = 0
        self.ranges_used = 0
        c = config
        self._odom_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array(c.odom_sigmas, dtype=float))
        self._range_noise = _robust(c.range_kernel, c.range_kernel_k,
                                    gtsam.noiseModel.Isotropic.Sigma(1, c.range_sigma_m))
        self._beacon_noise = gtsam.noiseModel.Isotropic.Sigma(2, c.beacon_sigma_m)
        self._walk_noise = gtsam.noiseModel.Diagonal.Sigmas(
            np.array(c.calibration_walk_sigmas, dtype=float) * math.sqrt(CALIBRATION_SEGMENT_S))

    def _new_smoother(self):
        g = self._g
        p = g.ISAM2Params()
        p.setRelinearizeThreshold(RELINEARIZE_THRESHOLD)
        p.relinearizeSkip = RELINEARIZE_SKIP
        lag = self.config.smoother_lag_s
        return g.IncrementalFixedLagSmoother(1e12 if math.isinf(lag) else float(lag), p)

    # -- keys -------------------------------------------------------------------------
    def _x(self, k: int) -> int:
        return self._g.symbol("x", k)

    def _b(self, bid: int) -> int:
        return self._g.symbol("b", bid)

    def _q(self, j: int) -> int:
        return self._g.symbol("q", j)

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
        a = _finite_array("pose", pose, 3)
        t = self._check_time(t_s, strict=False)
        s = np.array(sigmas if sigmas is not None else self.config.prior_sigmas, dtype=float)
        if s.shape != (3,) or not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise InputError(f"sigmas must be 3 positive numbers, got {sigmas!r}")
        self._k = 0
        self._times.append(t)
        self._start(self._g.Pose2(a[0], a[1], a[2]), s, np.zeros(3),
                    np.array(self.config.calibration_prior_sigmas, dtype=float))

    def _start(self, pose, sigmas: np.ndarray, cal: np.ndarray, cal_sigmas: np.ndarray) -> None:
        """Prior on the latest pose (and the calibration) in the current smoother."""
        g = self._g
        t = self._times[-1]
        key = self._x(self._k)
        self._graph.add(g.PriorFactorPose2(key, pose, g.noiseModel.Diagonal.Sigmas(sigmas)))
        self._values.insert(key, pose)
        self._stamps[key] = t
        self._pred = pose
        self._pred_cov_xy = float(max(sigmas[0], sigmas[1]) ** 2)
        if self.config.estimate_odom_calibration:
            self._cal_j = max(self._cal_j + 1, self._segment(t))
            q = self._q(self._cal_j)
            self._graph.add(g.PriorFactorVector(q, cal.copy(), g.noiseModel.Diagonal.Sigmas(cal_sigmas)))
            self._values.insert(q, cal.copy())
            self._persistent = {q}

    def _segment(self, t: float) -> int:
        return int(math.floor((t - self._times[0]) / CALIBRATION_SEGMENT_S))

    def _require_init(self) -> None:
        if self._k < 0:
            raise InputError("Localizer is not initialized: call initialize(t_s, pose) first")

    def add_odometry(self, t_s: float, delta, sigmas: tuple[float, float, float] | None = None) -> int:
        """Add pose ``k+1`` at ``t_s`` from the body-frame increment ``delta`` ``(dx, dy, dyaw)``; returns ``k+1``.

        ``delta`` is the raw odometry; with ``estimate_odom_calibration`` the graph corrects it.
        """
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
        k = self._k + 1
        if self.config.estimate_odom_calibration:
            j = self._segment(t)
            if j > self._cal_j:
                q_old, q_new = self._q(self._cal_j), self._q(j)
                self._graph.add(g.BetweenFactorVector(q_old, q_new, np.zeros(3), self._walk_noise))
                self._values.insert(q_new, self._cal.copy())
                self._persistent.discard(q_old)
                self._persistent.add(q_new)
                self._cal_j = j
            self._graph.add(g.CustomFactor(noise, [self._x(self._k), self._x(k), self._q(self._cal_j)],
                                           _calibrated_odometry_error(d, dt)))
            c = self.calibration().apply(d, dt)
            dp = g.Pose2(c.x_m, c.y_m, c.yaw_rad)
        else:
            dp = g.Pose2(d[0], d[1], d[2])
            self._graph.add(g.BetweenFactorPose2(self._x(self._k), self._x(k), dp, noise))
        self._pred = self._pred.compose(dp)
        self._values.insert(self._x(k), self._pred)
        self._stamps[self._x(k)] = t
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
        gate = max(GPS_GATE_M, GPS_GATE_SIGMAS * math.sqrt(sig ** 2 + self._pose_var_xy()))
        if innov > gate:
            self.gps_rejected += 1
            return False
        # kernel width grows with the pose uncertainty (Mahalanobis-style): after a
        # dropout the first fixes are far from the drifted estimate but not outliers
        k_eff = GPS_KERNEL_K * math.sqrt(1.0 + self._pose_var_xy() / sig ** 2)
        noise = _robust(self.config.gps_kernel, k_eff, g.noiseModel.Isotropic.Sigma(2, sig))
        self._graph.add(g.PoseTranslationPrior2D(self._x(self._k), g.Point2(z[0], z[1]), noise))
        self.gps_used += 1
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
        c = g.symbol("c", 0)
        if (cfgc.estimate_range_bias or cfgc.estimate_range_scale) and not self._bias_added:
            if cfgc.estimate_range_scale:
                self._graph.add(g.PriorFactorVector(c, np.array([1.0, 0.0]), g.noiseModel.Diagonal.Sigmas(
                    np.array([cfgc.range_scale_prior_sigma, cfgc.range_bias_prior_sigma_m]))))
                self._values.insert(c, np.array([1.0, 0.0]))
            else:
                self._graph.add(g.PriorFactorDouble(c, 0.0, g.noiseModel.Isotropic.Sigma(1, cfgc.range_bias_prior_sigma_m)))
                self._values.insert(c, 0.0)
            self._persistent.add(c)
            self._bias_added = True
        if beacon_id not in self._beacon_added:
            xy = self._beacons[beacon_id]
            self._graph.add(g.PriorFactorPoint2(b, g.Point2(xy[0], xy[1]), self._beacon_noise))
            self._values.insert(b, g.Point2(xy[0], xy[1]))
            self._persistent.add(b)
            self._beacon_added.add(beacon_id)
        noise = self._range_noise if sigma_m is None else _robust(
            self.config.range_kernel, self.config.range_kernel_k,
            g.noiseModel.Isotropic.Sigma(1, V.positive("add_range", "sigma_m", sigma_m)))
        if self.config.estimate_range_scale and self._frozen_cal is None \
                and self.ranges_used >= self.config.range_calibration_count:
            self._solve()
            ac = self._smoother.calculateEstimateVector(c)
            self._frozen_cal = (float(ac[0]), float(ac[1]))
        if self._frozen_cal is not None:
            a, c0 = self._frozen_cal
            sig = (self.config.range_sigma_m if sigma_m is None else float(sigma_m)) / max(a, 1e-6)
            self._graph.add(g.RangeFactor2D(self._x(self._k), b, (r - c0) / a, _robust(
                self.config.range_kernel, self.config.range_kernel_k, g.noiseModel.Isotropic.Sigma(1, sig))))
        elif self.config.estimate_range_scale:
            self._graph.add(g.CustomFactor(noise, [self._x(self._k), b, c], _scaled_range_error(r)))
        elif self.config.estimate_range_bias:
            self._graph.add(g.RangeFactorWithTransformBias2D(self._x(self._k), b, c, r, noise, g.Pose2()))
        else:
            self._graph.add(g.RangeFactor2D(self._x(self._k), b, r, noise))
        self.ranges_used += 1

    def add_relative_pose(self, i: int, j: int, delta, sigmas: tuple[float, float, float]) -> None:
        """A relative-pose factor between poses ``i`` and ``j`` (e.g. ICP scan matching).

        Both must still be in the smoother window (index ``>= first_live_index``).
        """
        self._require_init()
        g = self._g
        for name, v in (("i", i), ("j", j)):
            if not isinstance(v, (int, np.integer)) or not 0 <= v <= self._k:
                raise InputError(f"{name} must be an existing pose index in [0, {self._k}], got {v!r}")
            if v < self._first_live:
                raise InputError(f"{name}={v} is older than the smoother window (smoother_lag_s="
                                 f"{self.config.smoother_lag_s}; oldest live pose {self._first_live})")
        d = _finite_array("relative pose delta", delta, 3)
        s = _finite_array("relative pose sigmas", sigmas, 3)
        if np.any(s <= 0):
            raise InputError(f"relative pose sigmas must be > 0, got {s.tolist()}")
        noise = _robust(self.config.relative_kernel, self.config.relative_kernel_k, g.noiseModel.Diagonal.Sigmas(s))
        self._graph.add(g.BetweenFactorPose2(self._x(int(i)), self._x(int(j)), g.Pose2(*d), noise))

    @property
    def first_live_index(self) -> int:
        """Oldest pose index still in the smoother window (older ones are marginalized)."""
        return self._first_live

    # -- solve ------------------------------------------------------------------------
    def _pose_now(self, k: int) -> np.ndarray:
        key = self._x(k)
        if self._values.exists(key):
            p = self._values.atPose2(key)
        else:
            p = self._smoother.calculateEstimatePose2(key)
        return np.array([p.x(), p.y(), p.theta()])

    def _solve(self) -> None:
        """Push the pending factors into the smoother (restarting it if GTSAM fails)."""
        t_now = self._times[-1]
        for key in self._persistent:
            self._stamps[key] = t_now
        # poses the smoother is about to marginalize: keep their (smoothed) estimate
        horizon = t_now - self.config.smoother_lag_s
        while self._first_live < self._k and self._times[self._first_live] < horizon:
            self._smoothed.append(self._pose_now(self._first_live))
            self._first_live += 1
        try:
            self._smoother.update(self._graph, self._values, self._stamps)
        except RuntimeError:
            self._reset()
            self._smoother.update(self._graph, self._values, self._stamps)
        self._graph = self._g.NonlinearFactorGraph()
        self._values = self._g.Values()
        self._stamps = {}

    def _reset(self) -> None:
        """Restart the smoother at the latest prediction with an inflated covariance."""
        g = self._g
        self.n_resets += 1
        while self._first_live < self._k:
            self._smoothed.append(self._pose_now(self._first_live))
            self._first_live += 1
        pose = self._pred
        cov = self._last_cov
        base = np.array(self.config.prior_sigmas, dtype=float)
        sig = base if not np.all(np.isfinite(cov)) else np.maximum(2.0 * np.sqrt(np.abs(np.diag(cov))), base)
        sig[:2] = np.maximum(sig[:2], math.sqrt(self._pred_cov_xy))
        self._smoother = self._new_smoother()
        self._graph = g.NonlinearFactorGraph()
        self._values = g.Values()
        self._stamps = {}
        self._beacon_added = set()
        self._bias_added = False
        self._persistent = set()  # beacons / range calibration are re-added on their next range
        self._start(pose, sig, self._cal, 0.5 * np.array(self.config.calibration_prior_sigmas, dtype=float))
        for key in self._persistent:
            self._stamps[key] = self._times[-1]

    def update(self, iterations: int = 1) -> LocalizationEstimate:
        """Smoother update with the factors added since the last call; the latest pose and covariance.

        iSAM2 does one Gauss-Newton step per update (relinearizing every
        ``RELINEARIZE_SKIP`` updates); ``iterations > 1`` adds steps without new
        factors, each relinearizing every variable (useful after a large correction).
        """
        self._require_init()
        t0 = time.perf_counter()
        resets_before = self.n_resets
        self._solve()
        if int(iterations) > 1:
            g = self._g
            isam = self._smoother.getISAM2()  # a reference: the smoother sees the result
            up = g.ISAM2UpdateParams()
            up.force_relinearize = True
            for _ in range(int(iterations) - 1):
                isam.update(g.NonlinearFactorGraph(), g.Values(), up)
        key = self._x(self._k)
        est = self._smoother.calculateEstimatePose2(key)
        if self.config.compute_covariance:
            cov = np.asarray(self._smoother.marginalCovariance(key))
            self._pred_cov_xy = float(max(cov[0, 0], cov[1, 1]))
            if self.n_resets == resets_before:
                # the restart prior inflates the last covariance of a regular update, never
                # its own (restart after restart would double it each time: σ ~ 1e89 m seen)
                self._last_cov = cov
        else:
            cov = np.full((3, 3), np.nan)
        if self.config.estimate_odom_calibration:
            self._cal = np.asarray(self._smoother.calculateEstimateVector(self._q(self._cal_j)), dtype=float)
        self._pred = est
        self._steps_since_est = 0
        ms = (time.perf_counter() - t0) * 1e3
        return LocalizationEstimate(self._times[-1], self._k, Pose2(est.x(), est.y(), est.theta()), cov,
                                    self.gps_used, self.gps_rejected, self.ranges_used, ms, self.n_resets)

    def calibration(self) -> OdomCalibration:
        """Latest odometry calibration estimate (identity when not estimated)."""
        a, gy, b = self._cal
        return OdomCalibration(1.0 + float(a), 1.0 + float(gy), float(b))

    def range_bias_m(self) -> float:
        """Current estimate of the shared range offset (0 when not estimated)."""
        if not self._bias_added:
            return 0.0 if self._frozen_cal is None else self._frozen_cal[1]
        c = self._g.symbol("c", 0)
        if self.config.estimate_range_scale:
            return float(self._smoother.calculateEstimateVector(c)[1])
        return float(self._smoother.calculateEstimateDouble(c))

    def range_scale(self) -> float:
        """Current estimate of the shared range scale (1 when not estimated)."""
        if not self.config.estimate_range_scale:
            return 1.0
        if not self._bias_added:
            return 1.0 if self._frozen_cal is None else self._frozen_cal[0]
        return float(self._smoother.calculateEstimateVector(self._g.symbol("c", 0))[0])

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """Smoothed estimate of every pose so far: ``(t_s (K,), poses (K, 3))``.

        Poses older than the window carry their estimate from just before they
        were marginalized (smoothed over ``smoother_lag_s``).
        """
        self._require_init()
        poses = np.empty((self._k + 1, 3))
        n = len(self._smoothed)
        if n:
            poses[:n] = np.array(self._smoothed)
        for k in range(n, self._k + 1):
            poses[k] = self._pose_now(k)
        return np.array(self._times), poses


def _rows(name: str, value, cols: int, n: int | None = None) -> np.ndarray:
    """``value`` as a finite float ``(n, cols)`` array (any row count when ``n`` is None)."""
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 1 and cols == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[1] != cols or (n is not None and a.shape[0] != n):
        want = f"({'N' if n is None else n}, {cols})"
        raise InputError(f"{name} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be finite")
    return a


def batch_smooth(t_s, odometry, gps_index, gps_xy, start_pose, config: LocalizerConfig | None = None, *,
                 initial=None, relative=None, relative_sigmas=None, prior_sigmas=None) -> np.ndarray:
    """Full-batch (offline) smoothing of a whole drive: ``(N+1, 3)`` poses (x m, y m, yaw rad, world frame).

    The factors and noise models of :class:`Localizer` with ``config``, in one graph: a prior
    on pose 0, the odometry (calibrated, with one calibration variable per calibration segment
    joined by the random walk, when ``config.estimate_odom_calibration``), each GPS fix as a
    ``PoseTranslationPrior2D`` with the configured robust kernel, and the optional relative-pose
    factors, solved by Levenberg-Marquardt from ``initial``. The final estimate no online or
    fixed-lag estimate beats on average (what evo scores for an offline SLAM run). No gate:
    meant for drives without gross GPS outliers.

    Args:
        t_s: ``(N+1,)`` pose times, s, increasing.
        odometry: ``(N, 3)`` raw body-frame increments ``(dx m, dy m, dyaw rad)`` from pose k to k+1.
        gps_index: ``(G,)`` indices of the poses with a fix; gps_xy: ``(G, 2)`` the fixes, world frame, m.
        start_pose: ``(3,)`` mean of the prior on pose 0 (x, y, yaw).
        config: noise models (default :class:`LocalizerConfig`).
        initial: ``(N+1, 3)`` initial estimate; default: dead reckoning from ``start_pose``.
        relative: ``(M, 5)`` rows ``(i, j, dx, dy, dyaw)``: relative poses of pose j in pose i's
            frame (e.g. ICP scan matching), with sigmas ``relative_sigmas`` ``(3,)`` (x m, y m, yaw rad).
        prior_sigmas: ``(3,)`` sigmas of the prior on pose 0 (default ``config.prior_sigmas``).

    Raises:
        InputError: an array of the wrong shape or not finite, times not increasing, an index
            outside ``[0, N]``, non-positive sigmas, ``relative`` without ``relative_sigmas``.
        ConfigError: ``config`` not a :class:`LocalizerConfig`.
    """
    import gtsam

    cfg = config or LocalizerConfig()
    if not isinstance(cfg, LocalizerConfig):
        raise ConfigError(f"config must be a LocalizerConfig, got {type(cfg).__name__}")
    t = _rows("t_s", t_s, 1)[:, 0]
    n = len(t) - 1
    if n < 0 or np.any(np.diff(t) <= 0):
        raise InputError(f"t_s must be at least one increasing time, got {len(t)} values")
    odom = _rows("odometry", odometry, 3, n)
    gk = np.asarray(gps_index)
    if gk.ndim != 1 or not np.issubdtype(gk.dtype, np.integer) or (len(gk) and (gk.min() < 0 or gk.max() > n)):
        raise InputError(f"gps_index must be (G,) ints in [0, {n}], got {gps_index!r}")
    gxy = _rows("gps_xy", gps_xy, 2, len(gk))
    start = _finite_array("start_pose", start_pose, 3)
    prior = _finite_array("prior_sigmas", cfg.prior_sigmas if prior_sigmas is None else prior_sigmas, 3)
    if np.any(prior <= 0):
        raise InputError(f"prior_sigmas must be > 0, got {prior.tolist()}")
    rel = np.zeros((0, 5)) if relative is None or np.size(relative) == 0 else _rows("relative", relative, 5)
    if len(rel):
        if relative_sigmas is None:
            raise InputError("relative needs relative_sigmas (x m, y m, yaw rad)")
        ij = rel[:, :2]
        if np.any(ij != np.round(ij)) or ij.min() < 0 or ij.max() > n:
            raise InputError(f"relative's first two columns must be pose indices in [0, {n}]")
        rel_sig = _finite_array("relative_sigmas", relative_sigmas, 3)
        if np.any(rel_sig <= 0):
            raise InputError(f"relative_sigmas must be > 0, got {rel_sig.tolist()}")
    X = lambda k: gtsam.symbol("x", k)  # noqa: E731
    Q = lambda j: gtsam.symbol("q", j)  # noqa: E731
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    if initial is None:
        init = np.empty((n + 1, 3))
        init[0] = start
        for k in range(n):
            p = gtsam.Pose2(*init[k]).compose(gtsam.Pose2(*odom[k]))
            init[k + 1] = (p.x(), p.y(), p.theta())
    else:
        init = _rows("initial", initial, 3, n + 1)
    for k in range(n + 1):
        values.insert(X(k), gtsam.Pose2(*init[k]))
    graph.add(gtsam.PriorFactorPose2(X(0), gtsam.Pose2(*start), gtsam.noiseModel.Diagonal.Sigmas(prior)))
    odom_noise = gtsam.noiseModel.Diagonal.Sigmas(np.array(cfg.odom_sigmas, dtype=float))
    seg = np.floor((t - t[0]) / CALIBRATION_SEGMENT_S).astype(int)
    if cfg.estimate_odom_calibration:
        walk = gtsam.noiseModel.Diagonal.Sigmas(np.array(cfg.calibration_walk_sigmas, dtype=float)
                                                * math.sqrt(CALIBRATION_SEGMENT_S))
        graph.add(gtsam.PriorFactorVector(Q(0), np.zeros(3), gtsam.noiseModel.Diagonal.Sigmas(
            np.array(cfg.calibration_prior_sigmas, dtype=float))))
        values.insert(Q(0), np.zeros(3))
        for j in range(1, int(seg[-1]) + 1):
            graph.add(gtsam.BetweenFactorVector(Q(j - 1), Q(j), np.zeros(3), walk))
            values.insert(Q(j), np.zeros(3))
    for k in range(n):
        if cfg.estimate_odom_calibration:
            graph.add(gtsam.CustomFactor(odom_noise, [X(k), X(k + 1), Q(int(seg[k + 1]))],
                                         _calibrated_odometry_error(odom[k], float(t[k + 1] - t[k]))))
        else:
            graph.add(gtsam.BetweenFactorPose2(X(k), X(k + 1), gtsam.Pose2(*odom[k]), odom_noise))
    gps_noise = _robust(cfg.gps_kernel, GPS_KERNEL_K, gtsam.noiseModel.Isotropic.Sigma(2, cfg.gps_sigma_m))
    for k, xy in zip(gk.tolist(), gxy):
        graph.add(gtsam.PoseTranslationPrior2D(X(int(k)), gtsam.Point2(float(xy[0]), float(xy[1])), gps_noise))
    if len(rel):
        rel_noise = _robust(cfg.relative_kernel, cfg.relative_kernel_k, gtsam.noiseModel.Diagonal.Sigmas(rel_sig))
        for r in rel:
            graph.add(gtsam.BetweenFactorPose2(X(int(r[0])), X(int(r[1])), gtsam.Pose2(*r[2:5]), rel_noise))
    res = gtsam.LevenbergMarquardtOptimizer(graph, values, gtsam.LevenbergMarquardtParams()).optimize()
    return np.array([[p.x(), p.y(), p.theta()] for p in (res.atPose2(X(k)) for k in range(n + 1))])
