"""Threat belief ``p_t(c)`` on a grid (stage layer).

Model
-----
The belief is a **probability hypothesis density on the grid**: ``D(c)`` is
the expected number of threats in cell ``c`` (so ``sum(D)`` is the expected
number of threats on the map). Read as a probability, ``p_t(c) = min(D(c), 1)``
is the probability that a threat is in ``c``; the two are equal whenever a
cell holds at most one threat, which is the case at map resolutions (≤ 1 m).
This handles any number of threats at once, each cell's value staying in
[0, 1].

Update from the robot's own observations ``o_t`` (a Bayes update, the PHD
filter's)::

    D'(c) = (1 - P_d(c)) D(c)  +  Σ_k  P_d(c) g_k(c) D(c) / (κ + Σ_c' P_d(c') g_k(c') D(c'))

* ``P_d(c) = detection_probability · seen(c)``: ``seen`` is what the robot's
  sensors cover this cycle (its own viewshed, 0..1 per cell). Cells it sees
  and where it detects nothing lose belief by the factor ``1 - P_d`` (negative
  information); cells it does not see keep theirs.
* ``g_k(c)``: Gaussian density (1/m²) of detection ``k`` at ``z_k`` given a
  threat at the centre of ``c``, std ``detection_sigma_m`` (position noise).
* ``κ``: false-alarm density, detections per m² per update (clutter): the
  larger it is, the less one detection moves the belief.

**Relation to the paper's normalized update.** Algorithm 1 writes
``p_t(c) = p_{t-1}(c) p(o_t|c) / Σ_j p_{t-1}(c_j) p(o_t|c_j)``: one threat
that surely exists, whose position is a distribution over cells. It is the
special case of the update above with one detection, ``P_d = 1`` on every cell
and ``κ = 0``: the first term vanishes and the second is exactly the paper's
ratio with ``p(o_t|c) = g(c)`` (``sum(D)`` stays 1). :meth:`ThreatBelief.updated`
with ``normalized=True`` applies that literal form (tested equal).

Prior and motion
----------------
:meth:`ThreatBelief.from_prior`: every known threat adds its existence
probability spread as a Gaussian of std ``sigma_m`` (the exact cell integral),
on top of a low uniform ``background_density_per_m2`` for threats nobody knows
about. :meth:`ThreatBelief.predicted` moves the belief forward by ``dt_s``:
a Gaussian spread of std ``threat_speed_mps · dt_s`` (a threat that may walk at
that speed in any direction, through walls too: the model knows no map; mass
that walks off the map is lost) and a
relaxation towards the background with time constant ``forget_time_s`` (cells
cleared long ago may hold a threat again).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter
from scipy.special import ndtr

from encomp._validate import as_float_array, check_fields, in_range, non_negative, positive
from encomp.errors import ConfigError, GridError, InputError
from encomp.grid import GridSpec

__all__ = ["ThreatBeliefConfig", "KnownThreat", "ThreatObservation", "ThreatBelief"]


@dataclass(frozen=True)
class ThreatBeliefConfig:
    """Parameters of the threat belief (units in the names).

    Attributes:
        background_density_per_m2: prior density of unknown threats, 1/m² (per cell: × cell area).
        detection_probability: P_d of a threat in a cell the robot sees, [0, 1].
        false_alarm_density_per_m2: κ, false detections per m² per update (> 0).
        detection_sigma_m: std of a detection's position error, m.
        threat_speed_mps: speed at which belief spreads in :meth:`ThreatBelief.predicted`, m/s.
        forget_time_s: time constant of the relaxation towards the background (inf: never).
    """

    background_density_per_m2: float = 1e-5
    detection_probability: float = 0.9
    false_alarm_density_per_m2: float = 1e-4
    detection_sigma_m: float = 1.0
    threat_speed_mps: float = 0.0
    forget_time_s: float = math.inf

    def __post_init__(self) -> None:
        check_fields(
            self,
            background_density_per_m2=non_negative,
            detection_probability=(in_range, 0.0, 1.0),
            false_alarm_density_per_m2=positive,
            detection_sigma_m=positive,
            threat_speed_mps=non_negative,
        )
        f = self.forget_time_s
        if not (isinstance(f, (int, float)) and not isinstance(f, bool) and f > 0):
            raise ConfigError(f"ThreatBeliefConfig.forget_time_s must be > 0 (inf allowed), got {f!r}")


@dataclass(frozen=True)
class KnownThreat:
    """A threat known a priori: position (m), its uncertainty (std, m) and existence probability."""

    xy_m: tuple[float, float]
    sigma_m: float = 2.0
    probability: float = 1.0

    def __post_init__(self) -> None:
        xy = as_float_array("KnownThreat.xy_m", self.xy_m)
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            raise InputError(f"KnownThreat.xy_m must be two finite numbers, got {self.xy_m!r}")
        object.__setattr__(self, "xy_m", (float(xy[0]), float(xy[1])))
        try:
            positive("KnownThreat", "sigma_m", self.sigma_m)
            in_range("KnownThreat", "probability", self.probability, 0.0, 1.0)
        except ConfigError as exc:
            raise InputError(str(exc)) from None


@dataclass(frozen=True)
class ThreatObservation:
    """What the robot observed about threats in one cycle.

    Attributes:
        seen: ``(nx, ny)`` in [0, 1]: how surely the robot's sensors covered each cell
            (its own viewshed: 1 seen, 0 not seen).
        detections_xy: ``(K, 2)`` detected threat positions, world m (K may be 0).
    """

    seen: np.ndarray
    detections_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    def __post_init__(self) -> None:
        s = as_float_array("ThreatObservation.seen", self.seen)
        if s.ndim != 2:
            raise InputError(f"ThreatObservation.seen must be 2-D (nx, ny), got shape {s.shape}")
        bad = ~((s >= 0.0) & (s <= 1.0))
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise InputError(f"ThreatObservation.seen must be in [0, 1], got {s[i, j]} at cell ({i}, {j})")
        d = as_float_array("ThreatObservation.detections_xy", self.detections_xy)
        if d.size == 0:
            d = np.zeros((0, 2))
        if d.ndim != 2 or d.shape[1] != 2 or not np.all(np.isfinite(d)):
            raise InputError(f"ThreatObservation.detections_xy must be finite (K, 2), got shape {d.shape}")
        object.__setattr__(self, "seen", s)
        object.__setattr__(self, "detections_xy", d)

    @classmethod
    def from_robot_view(cls, height_m, grid: GridSpec, robot_xy, detections_xy=None, *,
                        sensor_height_m: float = 0.6, threat_height_m: float = 1.7, range_m: float = 60.0,
                        ground_m=None, underside_m=None) -> "ThreatObservation":
        """An observation whose ``seen`` is the robot's own viewshed: the cells where a
        threat's eye (``threat_height_m`` above the ground) would be in the line of sight
        of the robot's sensor (``sensor_height_m``), within ``range_m``."""
        from encomp.atave.viewshed import viewshed

        seen = viewshed(height_m, grid, robot_xy, sensor_height_m, threat_height_m, range_m,
                        ground_m=ground_m, underside_m=underside_m)
        return cls(seen.astype(np.float64), np.zeros((0, 2)) if detections_xy is None else detections_xy)


def _gauss_cell_mass(grid: GridSpec, mu: tuple[float, float], sigma: float) -> np.ndarray:
    """Exact probability mass of an isotropic Gaussian in every cell, ``(nx, ny)``."""
    ex = grid.x_min_m + np.arange(grid.nx + 1) * grid.resolution_m
    ey = grid.y_min_m + np.arange(grid.ny + 1) * grid.resolution_m
    px = np.diff(ndtr((ex - mu[0]) / sigma))
    py = np.diff(ndtr((ey - mu[1]) / sigma))
    return np.outer(px, py)


@dataclass(frozen=True)
class ThreatBelief:
    """Threat intensity ``D`` ``(nx, ny)`` (expected threats per cell) on ``grid``. Immutable.

    Use :attr:`p` for ``p_t(c)`` (probability a threat is in ``c``, in [0, 1]).
    """

    grid: GridSpec
    intensity: np.ndarray
    config: ThreatBeliefConfig = ThreatBeliefConfig()

    def __post_init__(self) -> None:
        if not isinstance(self.grid, GridSpec):
            raise GridError(f"ThreatBelief.grid must be a GridSpec, got {type(self.grid).__name__}")
        d = as_float_array("ThreatBelief.intensity", self.intensity)
        if d.shape != self.grid.shape:
            raise GridError(f"ThreatBelief.intensity has shape {d.shape}, grid needs {self.grid.shape}")
        bad = ~(d >= 0.0) | ~np.isfinite(d)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise InputError(f"ThreatBelief.intensity must be finite and >= 0, got {d[i, j]} at cell ({i}, {j})")
        if not isinstance(self.config, ThreatBeliefConfig):
            raise ConfigError(f"ThreatBelief.config must be a ThreatBeliefConfig, got {type(self.config).__name__}")
        object.__setattr__(self, "intensity", d)

    # -- construction -----------------------------------------------------------------
    @classmethod
    def from_prior(cls, grid: GridSpec, known: list[KnownThreat] | tuple[KnownThreat, ...] = (),
                   config: ThreatBeliefConfig = ThreatBeliefConfig()) -> "ThreatBelief":
        """Background density plus each known threat's Gaussian (module doc)."""
        cell_area = grid.resolution_m ** 2
        d = np.full(grid.shape, config.background_density_per_m2 * cell_area)
        for k, t in enumerate(known):
            if not isinstance(t, KnownThreat):
                raise InputError(f"known[{k}] must be a KnownThreat, got {type(t).__name__}")
            d += t.probability * _gauss_cell_mass(grid, t.xy_m, t.sigma_m)
        return cls(grid, d, config)

    @classmethod
    def from_probabilities(cls, grid: GridSpec, p: np.ndarray,
                           config: ThreatBeliefConfig = ThreatBeliefConfig()) -> "ThreatBelief":
        """A belief from per-cell probabilities ``(nx, ny)`` in [0, 1] (InputError outside)."""
        a = as_float_array("p", p)
        if a.shape != grid.shape:
            raise GridError(f"p has shape {a.shape}, grid needs {grid.shape}")
        bad = ~((a >= 0.0) & (a <= 1.0))
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise InputError(f"p must be probabilities in [0, 1], got {a[i, j]} at cell ({i}, {j})")
        return cls(grid, a.copy(), config)

    # -- views ------------------------------------------------------------------------
    @property
    def p(self) -> np.ndarray:
        """``p_t(c)``: probability that a threat is in each cell, ``(nx, ny)`` in [0, 1]."""
        return np.minimum(self.intensity, 1.0)

    @property
    def expected_count(self) -> float:
        """Expected number of threats on the map (``sum(D)``)."""
        return float(self.intensity.sum())

    # -- Bayes update -----------------------------------------------------------------
    def updated(self, obs: ThreatObservation, normalized: bool = False) -> "ThreatBelief":
        """Posterior after one observation (module doc for the formula).

        Args:
            obs: cells seen and detections of this cycle; ``obs.seen`` must be on this grid.
            normalized: apply the paper's literal single-threat normalized update
                (needs exactly one detection; ignores P_d, κ and ``seen``).
        """
        if not isinstance(obs, ThreatObservation):
            raise InputError(f"obs must be a ThreatObservation, got {type(obs).__name__}")
        if obs.seen.shape != self.grid.shape:
            raise GridError(f"obs.seen has shape {obs.seen.shape}, belief grid needs {self.grid.shape}")
        cfg = self.config
        d = self.intensity
        if normalized:
            if len(obs.detections_xy) != 1:
                raise InputError(
                    f"normalized=True needs exactly one detection, got {len(obs.detections_xy)}")
            w = d * self._likelihood(obs.detections_xy[0])
            total = w.sum()
            if not total > 0:
                raise InputError("normalized update: the detection has zero likelihood everywhere")
            return ThreatBelief(self.grid, w / total, cfg)
        pd = cfg.detection_probability * obs.seen
        out = (1.0 - pd) * d
        pdd = pd * d
        for z in obs.detections_xy:
            gd = pdd * self._likelihood(z)
            out += gd / (cfg.false_alarm_density_per_m2 + gd.sum())
        return ThreatBelief(self.grid, out, cfg)

    def _likelihood(self, z: np.ndarray) -> np.ndarray:
        """Gaussian density (1/m²) of a detection at ``z`` for a threat at each cell centre."""
        s = self.config.detection_sigma_m
        X, Y = self.grid.cell_centers()
        r2 = (X - z[0]) ** 2 + (Y - z[1]) ** 2
        return np.exp(-0.5 * r2 / (s * s)) / (2.0 * math.pi * s * s)

    # -- motion -----------------------------------------------------------------------
    def predicted(self, dt_s: float) -> "ThreatBelief":
        """Belief ``dt_s`` seconds later under the motion model (module doc)."""
        dt = float(dt_s)
        if not (math.isfinite(dt) and dt >= 0):
            raise InputError(f"dt_s must be finite and >= 0, got {dt_s!r}")
        cfg = self.config
        d = self.intensity
        sigma_cells = cfg.threat_speed_mps * dt / self.grid.resolution_m
        if sigma_cells > 1e-3:
            d = gaussian_filter(d, sigma_cells, mode="constant", cval=0.0, truncate=3.0)
        if math.isfinite(cfg.forget_time_s) and dt > 0:
            a = 1.0 - math.exp(-dt / cfg.forget_time_s)
            bg = cfg.background_density_per_m2 * self.grid.resolution_m ** 2
            d = (1.0 - a) * d + a * bg
        return ThreatBelief(self.grid, np.maximum(d, 0.0), cfg)
