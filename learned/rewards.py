"""The paper's reward terms on map layers (layer 3).

``r = R_cover + R_threat + R_goal + R_collision`` with

* cover ``λ_c Σ_cells C_ij · 1[cell ∈ ξ(s, a)]`` over the cells the robot sweeps
  executing ``a`` for one decision period (unicycle arc, robot disc),
* threat ``−λ_t Σ_cells T_ij · 1[cell ∈ ξ(s)]`` over the cells the robot occupies in ``s``,
* goal ``λ_g (d(s, g) − d(s', g))``,
* collision ``−λ_o`` if the swept arc crosses a cell the perception marks not traversable
  (``traversable_scan`` or ``traversable`` == 0: already inflated by the robot radius, so the
  centre line is tested), or,
  on maps without that layer, if a swept cell's height above the local ground exceeds ``h_max``.

Where the paper is loose: the cover term reads the ``shelter`` layer when the
map has it (cover spread around cover objects, since the raw cover density
is non-zero only *on* obstacles, so rewarding it would reward driving into
them), else ``cover``; the threat term reads ``tau`` (ATAVE's
``max_j v(c, v_j) p_t(v_j)``), else ``threat``/``belief``. Both are config fields.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from encomp._validate import check_fields, non_negative, positive
from encomp.errors import InputError
from encomp.geometry import Pose2
from encomp.grid import GridSpec
from encomp.maps import MultiMap

from learned.observe import IDENTITY, Rigid2, arc_points, local_ground_m

__all__ = ["RewardConfig", "RewardTerms", "reward_terms", "disc_cells", "REWARD_TERM_NAMES"]

REWARD_TERM_NAMES = ("cover", "threat", "goal", "collision")


@dataclass(frozen=True)
class RewardConfig:
    """Reward weights (paper defaults λ_c 0.5, λ_t 1.5, λ_g 1.0, λ_o 5.0) and geometry."""

    lambda_cover: float = 0.5
    lambda_threat: float = 1.5
    lambda_goal: float = 1.0
    lambda_collision: float = 5.0
    h_max_m: float = 0.5
    robot_radius_m: float = 0.3
    cover_layers: tuple[str, ...] = ("shelter", "cover")
    threat_layers: tuple[str, ...] = ("tau", "threat", "belief")
    #: traversability layers (1 free, 0 blocked, NaN unknown), first present wins; () = height rule only.
    #: ``traversable_scan`` (the latest scan alone, see encomp.evaluation.collect.LogReplay) before the fused one.
    collision_layers: tuple[str, ...] = ("traversable_scan", "traversable")

    def __post_init__(self) -> None:
        check_fields(self, lambda_cover=non_negative, lambda_threat=non_negative, lambda_goal=non_negative,
                     lambda_collision=non_negative, h_max_m=positive, robot_radius_m=positive)
        object.__setattr__(self, "cover_layers", tuple(self.cover_layers))
        object.__setattr__(self, "threat_layers", tuple(self.threat_layers))
        object.__setattr__(self, "collision_layers", tuple(self.collision_layers))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["cover_layers"] = list(self.cover_layers)
        d["threat_layers"] = list(self.threat_layers)
        d["collision_layers"] = list(self.collision_layers)
        return d


@dataclass(frozen=True)
class RewardTerms:
    """Weighted reward terms of one transition (signs included) and their sum."""

    cover: float
    threat: float
    goal: float
    collision: float

    @property
    def total(self) -> float:
        return self.cover + self.threat + self.goal + self.collision

    def as_array(self) -> np.ndarray:
        return np.array([self.cover, self.threat, self.goal, self.collision], dtype=np.float64)


def disc_cells(grid: GridSpec, pts_xy: np.ndarray, radius_m: float) -> np.ndarray:
    """Unique on-grid cells ``(K, 2)`` whose centre lies within ``radius_m`` of a point, or that contain one."""
    pts = np.asarray(pts_xy, dtype=np.float64).reshape(-1, 2)
    res = grid.resolution_m
    r_cells = int(np.ceil(radius_m / res)) + 1
    base = grid.world_to_cell(pts)
    di, dj = np.meshgrid(np.arange(-r_cells, r_cells + 1), np.arange(-r_cells, r_cells + 1), indexing="ij")
    cand = (base[:, None, :] + np.stack([di.ravel(), dj.ravel()], -1)[None]).reshape(-1, 2)
    owner = np.repeat(pts, di.size, axis=0)
    centres = grid.cell_to_world(cand)
    near = np.hypot(*(centres - owner).T) <= radius_m
    own = np.zeros(len(cand), dtype=bool)
    own[np.arange(len(pts)) * di.size + (di.size // 2)] = True  # the cell containing each point
    cand = cand[(near | own) & grid.in_bounds(cand)]
    return np.unique(cand, axis=0) if len(cand) else cand.reshape(0, 2)


def _layer(mm: MultiMap, names: tuple[str, ...], what: str) -> np.ndarray:
    for n in names:
        if n in mm:
            return np.asarray(mm[n], dtype=np.float64)
    raise InputError(f"maps: reward term '{what}' needs one of layers {list(names)}, map has {sorted(mm.layers)}")


def _cells_values(mm: MultiMap, layer: np.ndarray, pts_world: np.ndarray, radius_m: float,
                  transform: Rigid2) -> np.ndarray:
    pts = pts_world if transform.is_identity else transform.inverse_apply(pts_world)
    cells = disc_cells(mm.grid, pts, radius_m)
    if not len(cells):
        return np.zeros(0)
    return layer[cells[:, 0], cells[:, 1]]


def reward_terms(mm: MultiMap, pose: Pose2, next_pose: Pose2, action, goal_xy, dt_s: float,
                 cfg: RewardConfig = RewardConfig(), transform: Rigid2 = IDENTITY) -> RewardTerms:
    """Reward of one transition ``(s, a, s')`` on the maps of state ``s``.

    Args:
        mm: world-frame maps of ``s`` (cover or shelter, tau or threat, height).
        pose, next_pose: robot poses of ``s`` and ``s'`` (world).
        action: ``(v, ω)`` executed for ``dt_s``; ``ξ(s, a)`` is its arc swept by the robot disc.
        goal_xy: goal (world, m).
        transform: augmentation (maps read at ``A⁻¹ x``).
    Raises:
        InputError: NaN in the action, poses or goal; a needed layer missing.
    """
    v, w = (float(x) for x in action)
    g = np.asarray(goal_xy, dtype=np.float64).ravel()
    if not (np.isfinite(v) and np.isfinite(w)) or g.shape != (2,) or not np.all(np.isfinite(g)):
        raise InputError(f"reward_terms: action {action!r} and goal_xy {goal_xy!r} must be finite")
    res = mm.grid.resolution_m
    cover = np.nan_to_num(_layer(mm, cfg.cover_layers, "cover"), nan=0.0)
    threat = np.nan_to_num(_layer(mm, cfg.threat_layers, "threat"), nan=0.0)
    swept = arc_points(pose, v, w, dt_s, 0.5 * res)
    c_vals = _cells_values(mm, cover, swept, cfg.robot_radius_m, transform)
    t_vals = _cells_values(mm, threat, pose.xy[None], cfg.robot_radius_m, transform)
    collision = 0.0
    trav_name = next((n for n in cfg.collision_layers if n in mm), None)
    if trav_name is not None:
        tr = np.asarray(mm[trav_name], dtype=np.float64)
        vals = _cells_values(mm, tr, swept, 0.0, transform)
        if np.any(vals[np.isfinite(vals)] < 0.5):
            collision = -cfg.lambda_collision
    elif "height" in mm:
        h = np.asarray(mm["height"], dtype=np.float64)
        h_vals = _cells_values(mm, h, swept, cfg.robot_radius_m, transform)
        ground = local_ground_m(mm, pose.xy, transform=transform)
        with np.errstate(invalid="ignore"):
            if np.any(np.nan_to_num(h_vals - ground, nan=0.0) > cfg.h_max_m):
                collision = -cfg.lambda_collision
    d0 = float(np.hypot(*(pose.xy - g)))
    d1 = float(np.hypot(*(next_pose.xy - g)))
    return RewardTerms(cover=cfg.lambda_cover * float(c_vals.sum()),
                       threat=-cfg.lambda_threat * float(t_vals.sum()),
                       goal=cfg.lambda_goal * (d0 - d1),
                       collision=collision)
