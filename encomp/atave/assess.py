"""τ, ρ and φ: ATAVE's threat assessment (stage layer; paper Algorithm 1).

* **Vantage points** (the paper's LLA* reference: prioritized, late
  line-of-sight checks). The weight of a candidate vantage point ``v`` is the
  probability that a threat stands within ``vantage_radius_m`` of it: the
  belief summed over the square window of that half-side, clipped to 1
  (``vantage_radius_m = 0``: the cell's own ``p_t``, the paper literally).
  Candidates come lazily in descending weight; a candidate closer than
  ``2 · vantage_radius_m`` to a chosen one is suppressed (else the top cells
  of one belief blob would take every slot). Its viewshed is computed only
  when it can still raise τ somewhere in its range box (some cell there has
  ``τ < w``: the late check), and the loop stops when its weight is at most
  ``min(τ)`` over the whole map, when the weight falls below
  ``min_vantage_probability`` or after ``max_vantage_points`` viewsheds.
  So the cost grows with the vantage points actually needed.
* ``τ(c) = max_j v(c, v_j) · w_j`` (``combine="max"``, the paper) or
  ``1 - Π_j (1 - v w_j)`` (``combine="noisy_or"``: independent threats).
  ``v`` is the line of sight from the vantage point (eye ``eye_height_m``) to a
  target ``target_height_m`` above cell ``c`` (the robot's height), by the sweep
  of :func:`~encomp.atave.viewshed.viewshed_many` (``SWEEP_RAYS`` sight lines per
  cell, nearest-cell sampling).
* ``ρ(c, T) = max_k γ^k τ_k(c)`` over every cell (γ = ``GAMMA``): the paper's
  ``ρ(c, T) = max_k τ(c, r_k) · γ^k`` read as a cost field for the planner.
  ``T`` is the robot's predicted positions ``r_k``, one per step; it sets the
  time steps ``k``, and ``τ_k`` is τ under the belief predicted for step k
  (equal to τ for static threats, so then ρ = τ). Why every cell and not only
  the cells the prediction passes: the planner prices every cell a candidate
  route may cross, and a ρ that is 0 off the current prediction would make
  every other route look free. Without a trajectory ρ = τ (the ``k = 0`` term).
* ``φ(c, T) = ρ · (1 - M_c(c)) · M_g(c)``: ``M_c`` is the ``cover`` layer (raw
  cover density, the paper; ``cover_layer="shelter"``: cover spread around
  objects); NaN cover counts as no cover. ``M_g`` (``goal_weighting``):
  ``"distance"`` (default) ``floor + (1 - floor) · goal_dist`` — exposure costs
  more far from the goal, so cost falls towards the goal (the paper: the goal
  map "guides the robot's navigation"); ``"proximity"``
  ``floor + (1 - floor)(1 - goal_dist)``; ``"uniform"`` 1. The floor
  (``GOAL_WEIGHT_FLOOR``) keeps ``M_g > 0``, as Proposition V.1 assumes.
* ``belief_form``: ``"multi"`` (default) uses ``p_t`` as the per-cell threat
  probability of :mod:`encomp.atave.belief`; ``"single"`` first normalizes the
  belief to sum 1 (the paper's single-threat distribution).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from encomp._fastnp import nanmedian
from encomp._memo import LastResults
from encomp._validate import as_float_array, check_fields, in_range, non_negative, positive, positive_int
from encomp.errors import ConfigError, GridError, InputError
from encomp.grid import GridSpec
from encomp.maps import MultiMap
from encomp.atave._sweepcache import sweep_cache
from encomp.atave.viewshed import _check_height, _check_underside, _sweep_one, observer_ground_m

__all__ = [
    "AtaveConfig", "VantagePoints", "ThreatAssessment", "AtaveResult",
    "vantage_weights", "threat_tau", "rho", "phi", "goal_weight", "assess", "assess_moving",
]

_CHOICES = {
    "cover_layer": ("cover", "shelter"),
    "goal_weighting": ("distance", "proximity", "uniform"),
    "combine": ("max", "noisy_or"),
    "belief_form": ("multi", "single"),
}

#: discount per trajectory step of the exposure predicted at later steps (the paper's γ): a
#: threat predicted 35 steps ahead still weighs half (0.98^35 ≈ 0.5); static threats ignore it
GAMMA = 0.98
#: ``M_g`` never falls below this: exposure near the goal still costs half of what it costs far
#: from it, and ``M_g > 0`` as Proposition V.1 assumes
GOAL_WEIGHT_FLOOR = 0.5
#: sight lines per border cell of the τ sweep: one agrees with the exact per-cell check on
#: 0.98–0.99 of the cells on rough terrain with posts, two on 0.99 at twice the cost
#: (:mod:`encomp.atave.viewshed`)
SWEEP_RAYS = 1


@dataclass(frozen=True)
class AtaveConfig:
    """ATAVE parameters (module doc for τ, ρ and φ). Units in the names.

    Attributes:
        eye_height_m: threats' eye height above the ground they stand on, m.
        target_height_m: height above the ground a threat must see to see the robot, m.
        max_range_m: threats' sensing range, m (> 0).
        max_vantage_points, min_vantage_probability: the vantage loop's bounds (module doc).
        vantage_radius_m: a vantage point's weight is the belief within this half-side, m
            (0: the cell's own ``p_t``, the paper literally).
        cover_layer, goal_weighting, combine, belief_form: the readings of ``M_c``, ``M_g``,
            τ's combination and the belief (module doc).

    Raises:
        ConfigError: a field out of range or not one of its choices (names the field and value).
    """

    eye_height_m: float = 1.7
    target_height_m: float = 0.5
    max_range_m: float = 50.0
    max_vantage_points: int = 8
    #: 2 m: about 1.3 σ of a known threat's prior (σ 1.5 m in the Navigator's maps), so the
    #: vantage point gathers most of the prior's mass instead of the peak cell's share of it
    vantage_radius_m: float = 2.0
    min_vantage_probability: float = 0.02
    cover_layer: str = "cover"
    goal_weighting: str = "distance"
    combine: str = "max"
    belief_form: str = "multi"

    def __post_init__(self) -> None:
        check_fields(
            self,
            eye_height_m=non_negative,
            target_height_m=non_negative,
            max_range_m=positive,
            max_vantage_points=positive_int,
            vantage_radius_m=non_negative,
            min_vantage_probability=(in_range, 0.0, 1.0),
        )
        for name, allowed in _CHOICES.items():
            v = getattr(self, name)
            if v not in allowed:
                raise ConfigError(f"AtaveConfig.{name} must be one of {allowed}, got {v!r}")


@dataclass(frozen=True)
class VantagePoints:
    """Vantage points used for τ, in priority order.

    Attributes:
        ij: ``(M, 2)`` cells; xy_m: ``(M, 2)`` their centres, m; weight: ``(M,)`` w_j in [0, 1].
        n_considered: candidates taken from the priority queue (computed + skipped).
        n_skipped: candidates whose line-of-sight pass was skipped (could not raise τ).
    """

    ij: np.ndarray
    xy_m: np.ndarray
    weight: np.ndarray
    n_considered: int
    n_skipped: int


@dataclass(frozen=True)
class ThreatAssessment:
    """τ ``(nx, ny)`` in [0, 1] and the vantage points behind it."""

    tau: np.ndarray
    vantage: VantagePoints


@dataclass(frozen=True)
class AtaveResult:
    """All ATAVE layers ``(nx, ny)`` on ``grid``: belief p_t, τ, ρ, M_g and φ."""

    grid: GridSpec
    belief: np.ndarray
    tau: np.ndarray
    rho: np.ndarray
    goal_weight: np.ndarray
    phi: np.ndarray
    vantage: VantagePoints

    def as_multimap(self) -> MultiMap:
        return MultiMap(self.grid, {"belief": self.belief, "tau": self.tau, "rho": self.rho, "phi": self.phi})


# ----------------------------------------------------------------------------- internal functions
def _check_prob_layer(name: str, a, grid: GridSpec, allow_nan: bool = False) -> np.ndarray:
    x = as_float_array(name, a)
    if x.shape != grid.shape:
        raise GridError(f"{name} has shape {x.shape}, grid needs {grid.shape}")
    ok = (x >= 0.0) & (x <= 1.0)
    if allow_nan:
        ok |= np.isnan(x)
    if not ok.all():
        i, j = np.argwhere(~ok)[0]
        raise InputError(f"{name} must be in [0, 1]{' or NaN' if allow_nan else ''}, got {x[i, j]} at cell ({i}, {j})")
    return x


def vantage_weights(p: np.ndarray, grid: GridSpec, config: AtaveConfig) -> np.ndarray:
    """Candidate weights ``w(c)`` ``(nx, ny)`` in [0, 1] (module doc)."""
    x = _check_prob_layer("p", p, grid)
    if config.belief_form == "single":
        s = x.sum()
        x = x / s if s > 0 else x
    k = int(round(config.vantage_radius_m / grid.resolution_m))
    out = np.empty(grid.shape)
    _box_sum_clip(x, k, out)
    return out


@nb.njit(cache=True)
def _box_sum_clip(x, k, out):
    """Sum over the (2k+1)² window (zero outside the map), clipped to [0, 1]: two running-sum passes."""
    nx, ny = x.shape
    tmp = np.empty((nx, ny))
    for i in range(nx):
        acc = 0.0
        for j in range(min(k, ny)):
            acc += x[i, j]
        for j in range(ny):
            if j + k < ny:
                acc += x[i, j + k]
            if j - k - 1 >= 0:
                acc -= x[i, j - k - 1]
            tmp[i, j] = acc
    # the column sums run for all columns at once, row by row (contiguous reads); each column's
    # accumulator sees the same additions in the same order as a column-by-column loop
    acc = np.zeros(ny)
    for i in range(min(k, nx)):
        for j in range(ny):
            acc[j] += tmp[i, j]
    for i in range(nx):
        if i + k < nx:
            for j in range(ny):
                acc[j] += tmp[i + k, j]
        if i - k - 1 >= 0:
            for j in range(ny):
                acc[j] -= tmp[i - k - 1, j]
        for j in range(ny):
            out[i, j] = min(max(acc[j], 0.0), 1.0)


@nb.njit(cache=True)
def _fold(tau, vis, w, i0, i1, j0, j1, noisy_or):
    if noisy_or:
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                if vis[i, j]:
                    tau[i, j] = 1.0 - (1.0 - tau[i, j]) * (1.0 - w)
        return
    for i in range(i0, i1 + 1):
        trow = tau[i]
        vrow = vis[i]
        for j in range(j0, j1 + 1):
            t = trow[j]
            # a select, not a branch: the loop vectorizes (same values as the branchy form)
            trow[j] = w if (vrow[j] != 0) & (w > t) else t


@nb.njit(cache=True)
def _any_below(tau, i0, i1, j0, j1, w):
    """Whether some cell of the box has τ < w (stops at the first: usually a hidden cell nearby)."""
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            if tau[i, j] < w:
                return True
    return False


def _nanmedian(a: np.ndarray) -> float:
    return nanmedian(a)  # float(np.nanmedian(a)), bit for bit (encomp._fastnp)


# the map's median ground (observers on unknown cells): a pass over the map, which changes only
# when a scan is fused; memoized on its content
_NANMEDIAN = LastResults(_nanmedian, size=2)


def threat_tau(height_m, grid: GridSpec, p, config: AtaveConfig = AtaveConfig(), ground_m=None,
               underside_m=None, reuse_sweeps: bool = True) -> ThreatAssessment:
    """τ over the map from belief ``p`` ``(nx, ny)`` (probabilities) and heights ``(nx, ny)``.

    Lazy, prioritized vantage points (module doc): the priority queue is the
    weight map itself, popped by argmax, so only the candidates actually
    considered cost anything. ``ground_m``, ``underside_m``: optional surface threats
    and the robot stand on, and overhang undersides (see
    :func:`~encomp.atave.viewshed.viewshed_many`). ``reuse_sweeps``: reuse the previous
    call's sweeps where the map did not change (:mod:`encomp.atave._sweepcache`; bitwise
    the same τ, it only saves time when consecutive calls see similar maps).
    """
    h = _check_height(height_m, grid)
    gnd = h if ground_m is None else _check_height(ground_m, grid, "ground_m")
    under = _check_underside(underside_m, ground_m, grid)
    if under is not None:
        under = np.ascontiguousarray(under)
    has_under = under is not None
    uarr = under if has_under else h
    w = vantage_weights(p, grid, config)
    nx, ny = grid.shape
    tau = np.zeros(grid.shape)
    rc = config.max_range_m / grid.resolution_m
    rb = int(math.floor(rc))
    sup = int(math.ceil(2.0 * config.vantage_radius_m / grid.resolution_m))
    queue = w.copy()
    chosen: list[tuple[int, int, float]] = []
    n_considered = n_skipped = 0
    noisy = config.combine == "noisy_or"
    vis = np.zeros(grid.shape, dtype=np.uint8)
    off = np.empty(grid.shape, dtype=np.float32)
    global_min = 0.0
    min_cell = -1
    med_all = None
    cache = sweep_cache() if reuse_sweeps else None

    def observer_ground(i: int, j: int) -> float:
        nonlocal med_all
        g = float(gnd[i, j])
        if g != g:  # unknown cell: the module rule (a window's median, else the map's, computed once)
            if med_all is None:
                med_all = _NANMEDIAN(gnd)
            g = float(observer_ground_m(gnd, np.array([[i, j]]), median_m=med_all)[0])
        return g

    if cache is not None:
        cache.begin(h, gnd, under)
    while len(chosen) < config.max_vantage_points:
        c = int(np.argmax(queue))
        i, j = divmod(c, ny)
        wc = float(queue[i, j])
        if wc < config.min_vantage_probability or wc <= 0.0 or (not noisy and wc <= global_min):
            break  # nothing left in the queue can raise τ anywhere
        n_considered += 1
        i0, i1, j0, j1 = max(0, i - rb), min(nx - 1, i + rb), max(0, j - rb), min(ny - 1, j + rb)
        if not noisy and not _any_below(tau, i0, i1, j0, j1, wc):
            n_skipped += 1  # late check: this vantage point cannot raise τ in its range
            queue[i, j] = -1.0
            continue
        queue[max(0, i - sup): i + sup + 1, max(0, j - sup): j + sup + 1] = -1.0
        g = observer_ground(i, j)
        if cache is not None:
            cache.sweep(h, gnd, uarr, has_under, i, j, g + config.eye_height_m, g, config.target_height_m, rc, vis, off,
                        False, SWEEP_RAYS)
        else:
            _sweep_one(h, gnd, uarr, has_under, i, j, g + config.eye_height_m, g, config.target_height_m, rc, vis, off,
                       False, SWEEP_RAYS)
        _fold(tau, vis, wc, i0, i1, j0, j1, noisy)
        chosen.append((i, j, wc))
        if not noisy:
            # τ only rises (max-combine): while the cell that held the minimum kept its value the
            # minimum is unchanged, bit for bit; else one pass finds the new one (and its cell)
            if min_cell < 0 or tau.flat[min_cell] != global_min:
                min_cell = int(np.argmin(tau))
                global_min = float(tau.flat[min_cell])
    if cache is not None:
        cache.end()
    ij = np.array([[a, b] for a, b, _ in chosen], dtype=np.int64).reshape(-1, 2)
    vp = VantagePoints(ij=ij, xy_m=grid.cell_to_world(ij) if len(ij) else np.zeros((0, 2)),
                       weight=np.array([c for _, _, c in chosen], dtype=np.float64),
                       n_considered=n_considered, n_skipped=n_skipped)
    return ThreatAssessment(tau=tau, vantage=vp)


def rho(tau, grid: GridSpec, trajectory_xy=None, tau_index=None) -> np.ndarray:
    """ρ(c, T) = max_k γ^k τ_k(c) ``(nx, ny)`` over every cell (module doc).

    Args:
        tau: ``(nx, ny)`` τ, or ``(S, nx, ny)`` τ under predicted beliefs.
        trajectory_xy: ``(K, 2)`` predicted robot positions ``r_k`` (world frame, m), one per
            step: they set the steps ``k = 0 … K-1``; None: ρ = τ.
        tau_index: ``(K,)`` ints: which τ slice applies at step k (default: 0 for all).

    Raises:
        GridError: ``tau`` is not ``(nx, ny)`` or ``(S, nx, ny)`` on ``grid``.
        InputError: ``trajectory_xy`` not finite ``(K, 2)`` with K >= 1; ``tau_index`` of the
            wrong shape or out of ``[0, S)``.
    """
    t = as_float_array("tau", tau)
    if t.ndim == 2:
        t = t[None]
    if t.ndim != 3 or t.shape[1:] != grid.shape:
        raise GridError(f"tau has shape {np.shape(tau)}, grid needs {grid.shape} or (S, *{grid.shape})")
    if trajectory_xy is None:
        return t[0].copy()
    xy = as_float_array("trajectory_xy", trajectory_xy)
    if xy.ndim != 2 or xy.shape[1] < 2 or len(xy) == 0 or not np.all(np.isfinite(xy[:, :2])):
        raise InputError(f"trajectory_xy must be finite (K, 2) with K >= 1, got shape {xy.shape}")
    kidx = np.zeros(len(xy), dtype=np.int64) if tau_index is None else np.asarray(tau_index, dtype=np.int64)
    if kidx.shape != (len(xy),) or kidx.min() < 0 or kidx.max() >= len(t):
        raise InputError(f"tau_index must have shape ({len(xy)},) with values in [0, {len(t)}), got {tau_index!r}")
    out = np.zeros(grid.shape)
    if len(t) == 1 and not (np.any(t[0] < 0.0) or np.any(t[0] == np.inf)):
        # one τ for every step (static threats) in [0, inf) or NaN: with 0 < γ <= 1, γ^k τ
        # (k >= 1) never exceeds the k = 0 term, so the loop below is that term, bit for bit
        np.maximum(out, t[0], out=out)
        return out
    for k in range(len(xy)):
        np.maximum(out, (GAMMA ** k) * t[kidx[k]], out=out)
    return out


def goal_weight(goal_dist, grid: GridSpec, config: AtaveConfig = AtaveConfig()) -> np.ndarray:
    """``M_g`` ``(nx, ny)`` from the normalized goal distance layer (None: ones; NaN -> 1)."""
    if config.goal_weighting == "uniform" or goal_dist is None:
        return np.ones(grid.shape)
    gd = _check_prob_layer("goal_dist", goal_dist, grid, allow_nan=True)
    f = GOAL_WEIGHT_FLOOR
    x = gd if config.goal_weighting == "distance" else 1.0 - gd
    return np.where(np.isnan(gd), 1.0, f + (1.0 - f) * x)


def phi(rho_c, cover, m_g, grid: GridSpec) -> np.ndarray:
    """``φ = ρ · (1 - M_c) · M_g`` ``(nx, ny)``; NaN cover counts as no cover."""
    r = _check_prob_layer("rho", rho_c, grid)
    g = np.ones(grid.shape) if m_g is None else _check_prob_layer("m_g", m_g, grid)
    return _phi(r, cover, g, grid)


def _phi(r: np.ndarray, cover, g: np.ndarray, grid: GridSpec) -> np.ndarray:
    if cover is None:
        return r * g
    c = _check_prob_layer("cover", cover, grid, allow_nan=True)
    return r * np.where(np.isnan(c), 1.0, 1.0 - c) * g


@nb.njit(cache=True)
def _phi_fused(r, cover, has_cover, gd, has_goal, mode, floor, mg, out):
    """One pass: M_g from goal_dist and φ = ρ (1 - M_c) M_g. Returns the flat index of
    the first cover / goal_dist value outside [0, 1] (NaN allowed), -1 if none, and which."""
    nx, ny = r.shape
    for i in range(nx):
        for j in range(ny):
            g = 1.0
            if has_goal:
                d = gd[i, j]
                if d == d:
                    if not (0.0 <= d <= 1.0):
                        return i * ny + j, 1
                    x = d if mode == 0 else 1.0 - d
                    g = floor + (1.0 - floor) * x
            c = 0.0
            if has_cover:
                c = cover[i, j]
                if c != c:
                    c = 0.0
                elif not (0.0 <= c <= 1.0):
                    return i * ny + j, 0
            mg[i, j] = g
            out[i, j] = r[i, j] * (1.0 - c) * g
    return -1, -1


def assess(maps: MultiMap, belief_p, trajectory_xy=None, config: AtaveConfig = AtaveConfig(),
           tau_steps=None, tau_index=None) -> AtaveResult:
    """Algorithm 1 once: τ from ``maps['height']`` and ``belief_p``, then ρ along the trajectory and φ.

    Args:
        maps: MultiMap with ``height`` and, when present, ``cover``/``shelter``, ``goal_dist``
            ``ground`` (bare terrain the threats and the robot stand on; default ``height``) and
            ``underside`` (overhang undersides, NaN where solid; needs ``ground``).
        belief_p: ``(nx, ny)`` ``p_t`` on ``maps.grid``, or a :class:`ThreatBelief` (its grid
            must be ``maps.grid``: GridError otherwise).
        trajectory_xy: ``(K, 2)`` predicted robot positions (None: ρ = τ).
        tau_steps, tau_index: optional τ under predicted beliefs (see :func:`rho`).
    """
    if not isinstance(maps, MultiMap):
        raise InputError(f"maps must be a MultiMap, got {type(maps).__name__}")
    grid = maps.grid
    if "height" not in maps:
        raise InputError(f"maps needs a 'height' layer (has: {sorted(maps.layers)})")
    from encomp.atave.belief import ThreatBelief

    if isinstance(belief_p, ThreatBelief):
        if not belief_p.grid.same_as(grid):
            raise GridError(f"belief grid {belief_p.grid} does not match maps grid {grid}")
        belief_p = belief_p.p
    p = as_float_array("belief_p", belief_p)  # threat_tau checks it (named "p")
    ta = threat_tau(maps["height"], grid, p, config, ground_m=maps.get("ground"), underside_m=maps.get("underside"))
    taus = ta.tau if tau_steps is None else np.concatenate([ta.tau[None], np.asarray(tau_steps)], axis=0)
    r = rho(taus, grid, trajectory_xy, tau_index)
    layer = config.cover_layer
    if layer == "shelter" and "shelter" not in maps:
        raise InputError(f"AtaveConfig.cover_layer='shelter' but maps has no 'shelter' layer (has: {sorted(maps.layers)})")
    cover = maps.get(layer)
    gd = maps.get("goal_dist")
    use_goal = gd is not None and config.goal_weighting != "uniform"
    c_arr = np.asarray(cover, dtype=np.float64) if cover is not None else r
    g_arr = np.asarray(gd, dtype=np.float64) if use_goal else r
    mg = np.empty(grid.shape)
    ph = np.empty(grid.shape)
    bad, which = _phi_fused(r, c_arr, cover is not None, g_arr, use_goal,
                            0 if config.goal_weighting == "distance" else 1, GOAL_WEIGHT_FLOOR, mg, ph)
    if bad >= 0:
        i, j = divmod(int(bad), grid.ny)
        name, arr = (layer, c_arr) if which == 0 else ("goal_dist", g_arr)
        raise InputError(f"maps['{name}'] must be in [0, 1] or NaN, got {arr[i, j]} at cell ({i}, {j})")
    return AtaveResult(grid=grid, belief=p, tau=ta.tau, rho=r, goal_weight=mg, phi=ph, vantage=ta.vantage)


def assess_moving(maps: MultiMap, belief, trajectory_xy, times_s, config: AtaveConfig = AtaveConfig(),
                  prediction_step_s: float = 2.0, max_predictions: int = 4) -> AtaveResult:
    """:func:`assess` for moving threats: ``τ_k`` under the belief predicted to each step's time.

    The belief (:class:`~encomp.atave.belief.ThreatBelief`) is predicted every
    ``prediction_step_s`` seconds after ``times_s[0]`` (at most ``max_predictions``
    times beyond t0, so the cost stays bounded); step k uses the latest
    prediction not after ``times_s[k]``.

    Args:
        trajectory_xy: ``(K, 2)`` predicted robot positions; times_s: ``(K,)`` non-decreasing times, s.
    """
    from encomp.atave.belief import ThreatBelief

    if not isinstance(belief, ThreatBelief):
        raise InputError(f"belief must be a ThreatBelief, got {type(belief).__name__}")
    t = as_float_array("times_s", times_s)
    xy = as_float_array("trajectory_xy", trajectory_xy)
    if t.ndim != 1 or len(t) != len(xy) or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise InputError(f"times_s must be finite, non-decreasing, one per trajectory point ({len(xy)}), got shape {t.shape}")
    if not prediction_step_s > 0:
        raise InputError(f"prediction_step_s must be > 0, got {prediction_step_s!r}")
    dt = t - t[0]
    n_pred = int(min(max_predictions, np.floor(dt[-1] / prediction_step_s)))
    steps = []
    for m in range(1, n_pred + 1):
        p_m = belief.predicted(m * prediction_step_s).p
        steps.append(threat_tau(maps["height"], maps.grid, p_m, config, ground_m=maps.get("ground"),
                                underside_m=maps.get("underside")).tau)
    idx = np.minimum(np.floor(dt / prediction_step_s).astype(np.int64), n_pred)
    return assess(maps, belief.p, xy, config, tau_steps=np.stack(steps) if steps else None, tau_index=idx)
