"""Observation spec, action space and the CQL configuration (layer 3).

The critic's state is the paper's ``s = [C, T, H, M_g, p_r, p_g]`` made
robot-centric: a square crop of the map stack rotated into the robot's heading
(robot at the crop centre, +x forward, +y left) plus the goal expressed in the
robot frame. ``p_r`` is the origin of that frame, so it enters through the
crop's placement and the relative goal vector rather than as raw world
coordinates (which would not generalize across worlds).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from encomp._validate import check_fields, finite, in_range, non_negative, positive, positive_int
from encomp.errors import ConfigError

__all__ = ["ObservationSpec", "ActionSpace", "CQLConfig", "MAP_CHANNELS", "VECTOR_FIELDS"]

#: Channels stored per frame in the dataset; the goal channel is computed from the
#: goal vector at batch time (it is a deterministic function of it).
MAP_CHANNELS = ("cover", "threat", "height")
#: Robot-frame goal vector fed next to the CNN features.
VECTOR_FIELDS = ("goal_x_r", "goal_y_r", "goal_dist")


@dataclass(frozen=True)
class ObservationSpec:
    """Shape and meaning of one critic observation.

    Attributes:
        crop_cells: edge of the square robot-centric crop, cells.
        crop_resolution_m: cell edge of the crop, m.
        map_channels: stored channels, in order (``cover`` [0, 1], ``threat`` [0, 1],
            ``height`` m above the local ground, clipped to ``height_clip_m``).
        goal_channel: append the paper's goal map ``M_g`` (normalized distance to the goal
            per crop cell) as the last CNN channel.
        goal_scale_m: the goal vector is divided by this before entering the network.
        height_clip_m: heights above ground are clipped to ``[0, height_clip_m]``.
    """

    crop_cells: int = 32
    crop_resolution_m: float = 0.5
    map_channels: tuple[str, ...] = MAP_CHANNELS
    goal_channel: bool = True
    goal_scale_m: float = 30.0
    height_clip_m: float = 3.0

    def __post_init__(self) -> None:
        check_fields(self, crop_cells=positive_int, crop_resolution_m=positive, goal_scale_m=positive,
                     height_clip_m=positive)
        object.__setattr__(self, "map_channels", tuple(self.map_channels))
        if not self.map_channels or any(not isinstance(c, str) for c in self.map_channels):
            raise ConfigError(f"ObservationSpec.map_channels must be non-empty strings, got {self.map_channels!r}")

    @property
    def n_cnn_channels(self) -> int:
        return len(self.map_channels) + (1 if self.goal_channel else 0)

    @property
    def n_vector(self) -> int:
        return len(VECTOR_FIELDS)

    @property
    def crop_size_m(self) -> float:
        return self.crop_cells * self.crop_resolution_m

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["map_channels"] = list(self.map_channels)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ObservationSpec":
        d = dict(d)
        d["map_channels"] = tuple(d.get("map_channels", MAP_CHANNELS))
        try:
            return cls(**d)
        except TypeError as exc:
            raise ConfigError(f"ObservationSpec fields: {exc}") from None


@dataclass(frozen=True)
class ActionSpace:
    """The robot's (v, ω) box (paper: v ∈ [0, 2] m/s, ω ∈ [-1.5, 1.5] rad/s) and a grid over it.

    The grid (``n_v`` × ``n_omega`` actions) is the discrete action set of the
    discrete critic and the set the Bellman target maximizes over in both modes.
    """

    v_min_mps: float = 0.0
    v_max_mps: float = 2.0
    omega_max_radps: float = 1.5
    n_v: int = 5
    n_omega: int = 7

    def __post_init__(self) -> None:
        check_fields(self, v_min_mps=non_negative, v_max_mps=positive, omega_max_radps=positive,
                     n_v=positive_int, n_omega=positive_int)
        if self.v_max_mps <= self.v_min_mps:
            raise ConfigError(f"ActionSpace.v_max_mps must exceed v_min_mps, got {self.v_max_mps!r}")

    def grid(self) -> np.ndarray:
        """``(n_v * n_omega, 2)`` float32 actions (v, ω), v-major."""
        v = np.linspace(self.v_min_mps, self.v_max_mps, self.n_v)
        w = np.linspace(-self.omega_max_radps, self.omega_max_radps, self.n_omega)
        vv, ww = np.meshgrid(v, w, indexing="ij")
        return np.stack([vv.ravel(), ww.ravel()], axis=1).astype(np.float32)

    def normalize(self, a):
        """Map (v, ω) to [-1, 1]² (works on numpy arrays and torch tensors)."""
        lo_v, hi_v = self.v_min_mps, self.v_max_mps
        v = (a[..., 0] - lo_v) / (hi_v - lo_v) * 2.0 - 1.0
        w = a[..., 1] / self.omega_max_radps
        return _stack_like(a, v, w)

    def clip(self, a: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=np.float64).copy()
        a[..., 0] = np.clip(a[..., 0], self.v_min_mps, self.v_max_mps)
        a[..., 1] = np.clip(a[..., 1], -self.omega_max_radps, self.omega_max_radps)
        return a

    def nearest_index(self, a: np.ndarray) -> np.ndarray:
        """Index into :meth:`grid` of the nearest grid action (in normalized units)."""
        g = self.normalize(self.grid().astype(np.float64))
        an = self.normalize(np.asarray(a, dtype=np.float64).reshape(-1, 2))
        d = ((an[:, None, :] - g[None, :, :]) ** 2).sum(-1)
        return np.argmin(d, axis=1)

    @property
    def volume(self) -> float:
        """Lebesgue measure of the action box in normalized units ([-1, 1]²): 4."""
        return 4.0


def _stack_like(a, v, w):
    try:
        import torch

        if isinstance(a, torch.Tensor):
            return torch.stack([v, w], dim=-1)
    except ImportError:  # pragma: no cover
        pass
    return np.stack([v, w], axis=-1)


@dataclass(frozen=True)
class CQLConfig:
    """CQL hyper-parameters (paper defaults: lr 1e-4, batch 256, γ 0.95, α 0.2).

    Attributes:
        action_mode: ``"continuous"`` (Q(s, a) takes the action as input; the
            log-sum-exp is estimated from ``n_sampled_actions`` uniform samples with
            importance weights, Kumar et al. 2020 CQL(H)) or ``"discrete"`` (one output
            per grid action; exact log-sum-exp; a candidate's action snaps to the grid).
            Default ``"discrete"``, chosen by measurement: on the same synthetic dataset
            (32k transitions) after 600 steps at paper defaults, discrete had the lower
            held-out TD error (1.45 vs 1.59), a positive conservatism gap (mean Q of data
            actions − uniform actions, +0.91 vs −0.06) and a slightly higher Spearman ρ
            with Monte-Carlo returns (0.645 vs 0.632), at a cheaper step. Scoring a
            candidate's (v, ω) interpolates the grid bilinearly (:class:`learned.critic.Critic`).
        tau: Polyak rate of the target networks.
        hidden: width of the MLP head; ``conv_channels`` the CNN widths.
        grad_clip: global gradient-norm clip (stability on small batches).
    """

    lr: float = 1e-4
    batch_size: int = 256
    gamma: float = 0.95
    alpha: float = 0.2
    tau: float = 0.005
    action_mode: str = "discrete"
    n_sampled_actions: int = 16
    hidden: int = 128
    conv_channels: tuple[int, ...] = (16, 32, 32)
    grad_clip: float = 10.0
    decision_dt_s: float = 1.0
    action_space: ActionSpace = field(default_factory=ActionSpace)

    def __post_init__(self) -> None:
        check_fields(self, lr=positive, batch_size=positive_int, gamma=(in_range, 0.0, 0.9999),
                     alpha=non_negative, tau=(in_range, 1e-6, 1.0), n_sampled_actions=positive_int,
                     hidden=positive_int, grad_clip=positive, decision_dt_s=positive)
        if self.action_mode not in ("continuous", "discrete"):
            raise ConfigError(f"CQLConfig.action_mode must be 'continuous' or 'discrete', got {self.action_mode!r}")
        object.__setattr__(self, "conv_channels", tuple(int(c) for c in self.conv_channels))
        if not self.conv_channels or any(c <= 0 for c in self.conv_channels):
            raise ConfigError(f"CQLConfig.conv_channels must be positive ints, got {self.conv_channels!r}")
        if isinstance(self.action_space, dict):
            object.__setattr__(self, "action_space", ActionSpace(**self.action_space))
        if not isinstance(self.action_space, ActionSpace):
            raise ConfigError(f"CQLConfig.action_space must be an ActionSpace, got {self.action_space!r}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["conv_channels"] = list(self.conv_channels)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "CQLConfig":
        d = dict(d)
        if "action_space" in d:
            d["action_space"] = ActionSpace(**d["action_space"])
        if "conv_channels" in d:
            d["conv_channels"] = tuple(d["conv_channels"])
        try:
            return cls(**d)
        except TypeError as exc:
            raise ConfigError(f"CQLConfig fields: {exc}") from None
