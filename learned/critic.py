"""The critic that ranks candidate paths by the conservative value (layer 3).

``critic.rank(state, candidates)`` scores the (v, ω) each candidate implies
(:func:`learned.observe.action_from_path`) with both twin Q networks and orders
the candidates by ``Q_min = min(Q_1, Q_2)``, highest first (rewards are
maximized; the paper's ``argmin Q_min`` is the same choice read as a cost).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from encomp.errors import InputError
from encomp.geometry import Pose2
from encomp.maps import MultiMap

from learned.checkpoint import CheckpointError, CriticFiles, load_critic_files
from learned.networks import build_inputs
from learned.observe import Action, action_from_path, goal_vector, robot_centric_crop
from learned.spec import ObservationSpec

__all__ = ["Critic", "CriticState", "Ranking", "ObservationSpecError", "load_default_critic", "DEFAULT_CHECKPOINT"]

DEFAULT_CHECKPOINT = Path(__file__).with_name("weights") / "critic.json"


class ObservationSpecError(InputError):
    """Maps given to the critic do not match the observation spec of its checkpoint."""


@dataclass(frozen=True)
class CriticState:
    """One critic state.

    Attributes:
        maps: ``(C, n, n)`` float32 robot-centric crop (``obs_spec.map_channels``).
        goal_r: ``(2,)`` goal in the robot frame, m.
        pose: robot pose in the world (used to turn candidate paths into actions).
    """

    maps: np.ndarray
    goal_r: np.ndarray
    pose: Pose2


@dataclass(frozen=True)
class Ranking:
    """Candidates ranked by ``Q_min``. Arrays are in the input order; ``order`` is best first."""

    order: np.ndarray
    q_min: np.ndarray
    q1: np.ndarray
    q2: np.ndarray
    actions: np.ndarray

    @property
    def best(self) -> int:
        return int(self.order[0])


def _path_of(c) -> np.ndarray:
    for attr in ("xy", "path_xy", "points_xy", "points", "path"):
        if hasattr(c, attr):
            return np.asarray(getattr(c, attr))
    return np.asarray(c)


class Critic:
    """A loaded twin-Q critic (CPU, eval mode)."""

    def __init__(self, files: CriticFiles):
        self.files = files
        self.twin = files.twin
        self.obs_spec: ObservationSpec = files.obs_spec
        self.config = files.config
        self.meta = files.meta
        self._grid_norm = self.config.action_space.normalize(torch.from_numpy(self.config.action_space.grid())).float()

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike) -> "Critic":
        return cls(load_critic_files(path))

    # -- states ---------------------------------------------------------------------
    def observe(self, maps: MultiMap, pose: Pose2, goal_xy, layer_map=None) -> CriticState:
        """Critic state from world-frame maps (perception + ATAVE), the robot pose and the goal."""
        if not isinstance(maps, MultiMap):
            raise InputError(f"maps must be a MultiMap, got {type(maps).__name__}")
        crop = robot_centric_crop(maps, pose, self.obs_spec, layer_map=layer_map)
        return CriticState(crop, goal_vector(pose, goal_xy).astype(np.float32), pose)

    def check_state(self, state: CriticState) -> None:
        sp = self.obs_spec
        want = (len(sp.map_channels), sp.crop_cells, sp.crop_cells)
        m = np.asarray(state.maps)
        if m.shape != want:
            raise ObservationSpecError(f"state.maps has shape {m.shape}, the checkpoint's obs_spec needs {want} "
                                       f"(channels {list(sp.map_channels)}, {sp.crop_cells} cells of "
                                       f"{sp.crop_resolution_m} m)")
        if not np.all(np.isfinite(m)):
            raise InputError("state.maps holds NaN or infinite values")
        g = np.asarray(state.goal_r)
        if g.shape != (2,) or not np.all(np.isfinite(g)):
            raise InputError(f"state.goal_r must be two finite numbers, got {state.goal_r!r}")

    # -- scoring --------------------------------------------------------------------
    #: intra-op threads for scoring: one state at a time is a few hundred µs of work, and on a
    #: loaded machine a multi-threaded (OpenMP) op waits for a descheduled thread (measured on
    #: the 2-core CI box: median 0.15 ms either way, 90th percentile 72 ms with 2 threads,
    #: 0.3 ms with 1; results bitwise equal). None keeps torch's process setting.
    inference_threads: int | None = 1

    def q_values(self, state: CriticState, actions) -> np.ndarray:
        """``(K, 2)`` twin Q values of actions ``(K, 2)`` (v m/s, ω rad/s) in ``state``."""
        n_threads = torch.get_num_threads()
        want = self.inference_threads
        if want is None or want == n_threads:
            return self._q_values(state, actions)
        torch.set_num_threads(want)
        try:
            return self._q_values(state, actions)
        finally:
            torch.set_num_threads(n_threads)

    @torch.no_grad()
    def _q_values(self, state: CriticState, actions) -> np.ndarray:
        self.check_state(state)
        a = np.asarray(actions, dtype=np.float32).reshape(-1, 2)
        if not np.all(np.isfinite(a)):
            raise InputError("actions hold NaN or infinite values")
        a = self.config.action_space.clip(a).astype(np.float32)
        f = self.files
        x, vec = build_inputs(torch.from_numpy(np.asarray(state.maps, np.float32))[None],
                              torch.from_numpy(np.asarray(state.goal_r, np.float32))[None],
                              self.obs_spec, f.map_mean, f.map_std)
        an = self.config.action_space.normalize(torch.from_numpy(a))[None]
        out = []
        for net in self.twin.nets():
            z = net.encode(x, vec)
            if self.config.action_mode == "continuous":
                out.append(net.q(z, an)[0])
            else:
                out.append(self._interpolate(net.q_all(z)[0], a))
        return torch.stack(out, dim=1).numpy().astype(np.float64)

    def _interpolate(self, q_grid: torch.Tensor, a: np.ndarray) -> torch.Tensor:
        """Discrete critic: bilinear interpolation of the grid Q values at actions ``a`` (K, 2).

        Training snaps dataset actions to the nearest grid action; scoring interpolates
        between the four surrounding grid actions so that candidates whose actions fall
        in the same bin are still told apart (and a grid action gets its own value).
        """
        sp = self.config.action_space
        q = q_grid.view(sp.n_v, sp.n_omega)
        fv = (a[:, 0] - sp.v_min_mps) / (sp.v_max_mps - sp.v_min_mps) * (sp.n_v - 1)
        fw = (a[:, 1] + sp.omega_max_radps) / (2 * sp.omega_max_radps) * (sp.n_omega - 1)
        fv = np.clip(fv, 0, sp.n_v - 1)
        fw = np.clip(fw, 0, sp.n_omega - 1)
        v0 = np.minimum(np.floor(fv).astype(int), max(sp.n_v - 2, 0))
        w0 = np.minimum(np.floor(fw).astype(int), max(sp.n_omega - 2, 0))
        v1 = np.minimum(v0 + 1, sp.n_v - 1)
        w1 = np.minimum(w0 + 1, sp.n_omega - 1)
        tv = torch.from_numpy(fv - v0).float()
        tw = torch.from_numpy(fw - w0).float()
        return ((1 - tv) * (1 - tw) * q[v0, w0] + (1 - tv) * tw * q[v0, w1]
                + tv * (1 - tw) * q[v1, w0] + tv * tw * q[v1, w1])

    def actions_for(self, state: CriticState, candidates: Sequence, speed_mps: float = 1.0) -> np.ndarray:
        """``(K, 2)`` actions the candidate paths imply (see :func:`action_from_path`)."""
        acts = [action_from_path(_path_of(c), state.pose, speed_mps=speed_mps, dt_s=self.config.decision_dt_s,
                                 action_space=self.config.action_space).as_array() for c in candidates]
        return np.array(acts, dtype=np.float64).reshape(-1, 2)

    def rank(self, state: CriticState, candidates: Sequence, speed_mps: float = 1.0) -> Ranking:
        """Order candidates (paths ``(N, 2)`` or objects with ``.xy``) by ``Q_min``, highest first.

        Ties keep the input order (stable sort).
        """
        if len(candidates) == 0:
            raise InputError("candidates is empty: nothing to rank")
        acts = self.actions_for(state, candidates, speed_mps)
        q = self.q_values(state, acts)
        qmin = q.min(axis=1)
        order = np.argsort(-qmin, kind="stable")
        return Ranking(order=order, q_min=qmin, q1=q[:, 0], q2=q[:, 1], actions=acts)

    def rank_actions(self, state: CriticState, actions) -> Ranking:
        """Like :meth:`rank` for explicit (v, ω) actions ``(K, 2)``."""
        a = np.asarray(actions, dtype=np.float64).reshape(-1, 2)
        if len(a) == 0:
            raise InputError("actions is empty: nothing to rank")
        q = self.q_values(state, a)
        qmin = q.min(axis=1)
        return Ranking(order=np.argsort(-qmin, kind="stable"), q_min=qmin, q1=q[:, 0], q2=q[:, 1], actions=a)


def load_default_critic() -> Critic:
    """The critic shipped in ``learned/weights/`` (see ``critic.json`` there for how it was trained)."""
    if not DEFAULT_CHECKPOINT.is_file():
        raise CheckpointError(f"{DEFAULT_CHECKPOINT}: the shipped critic is missing from this install")
    return Critic.from_checkpoint(DEFAULT_CHECKPOINT)
