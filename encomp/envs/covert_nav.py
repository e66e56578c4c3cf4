"""``encomp/CovertNav-v0``: covert navigation in the simulator as a :class:`gymnasium.Env`.

One step applies an action ``(v, ω)`` for ``action_period_s`` (default 1 s, the
critic's decision period; the simulator runs at 10 Hz inside), then takes one
LiDAR scan and builds the next observation.

Observation (``gymnasium.spaces.Dict``), the critic's state
``s = [C, T, H, M_g, p_r, p_g]`` made robot-centric (:mod:`learned.spec`):

* ``maps``: ``(C, n, n)`` float32, the crop the critic sees
  (:func:`learned.observe.robot_centric_crop`: channels ``ObservationSpec.map_channels``
  = cover [0, 1], threat [0, 1], height m above the local ground in
  ``[0, height_clip_m]``) plus, when ``ObservationSpec.goal_channel``, the paper's goal
  map ``M_g`` (:func:`learned.observe.goal_channel`) as the last channel. Indexed
  ``[c, u, w]``, ``u`` along the robot's +x (forward), ``w`` along +y (left), robot at the centre.
* ``goal``: ``(3,)`` float32 ``(x, y, distance)`` of the goal in the robot frame, m.
* ``robot``: ``(2,)`` float32 the robot's current ``(v m/s, ω rad/s)``.

The maps are the Navigator's planning maps, built by its own
:class:`~encomp.navigation.MapBuilder` as the offline dataset builds them
(:class:`encomp.evaluation.collect.LogReplay`): one LiDAR scan per step is fused into the
world-frame map, the threat belief (prior: the known threats' first positions) is
updated from the robot's viewshed and its own detections, and ATAVE's τ is the
``threat`` channel. The environment gives the agent its true pose:
it models sensing of the world, not localization (the Navigator runs the full stack).

Action: ``Box([0, -1.5], [2, 1.5])`` (the Jackal's v, ω limits, from
:class:`learned.spec.ActionSpace`). Out-of-box actions are clipped into the box
(``info["action_clipped"]``); a non-finite action raises :class:`~encomp.errors.InputError`.

Reward: the paper's ``R_cover + R_threat + R_goal + R_collision``
(:func:`learned.rewards.reward_terms` on the maps of the state the action was taken
in, weights :class:`learned.rewards.RewardConfig`; collision from the fused
``traversable`` layer); when the robot really hits an obstacle and the map term missed it,
the collision term ``−λ_o`` is applied from the simulator's truth. ``info["reward_terms"]`` holds the four terms.

Episode end: ``terminated`` when the goal is reached (within the scenario's
tolerance), the robot collides, or a threat detects it (the simulator's leaky
exposure model); ``truncated`` when the time limit passes first. The two are never
both true; ``step`` after either raises :class:`~encomp.errors.InputError` until ``reset``.

``reset(seed=s)`` seeds the simulator (odometry, GPS, LiDAR noise, detections) from the
environment's generator, so the same seed gives the same episode; with
``procedural="urban"`` (or forest / mixed) each reset draws a new world
(:func:`encomp.sim.generate`) from that generator instead of loading ``scenario``.

``render()`` (``render_mode="rgb_array"``): a top-down ``(H, W, 3)`` uint8 image of the
world (obstacles grey, cover green), the threats (red) with their range, the path so far
(blue), the robot and the goal (yellow). No matplotlib.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from encomp import _validate as V
from encomp.errors import ConfigError, InputError
from encomp.grid import GridSpec
from learned.observe import goal_channel, goal_vector, robot_centric_crop
from learned.rewards import REWARD_TERM_NAMES, RewardConfig, reward_terms
from learned.spec import ActionSpace, ObservationSpec

__all__ = ["CovertNavConfig", "CovertNavEnv"]


@dataclass(frozen=True)
class CovertNavConfig:
    """Settings of :class:`CovertNavEnv`.

    Attributes:
        scenario: scenario name (urban, forest, mixed) or a .toml path.
        procedural: a :func:`encomp.sim.generate` kind; when set, every reset draws a new world.
        action_period_s: how long one action is applied (a multiple of the 0.1 s simulator step).
        time_limit_s: episode time limit; None = the scenario's.
        map_resolution_m: cell size of the fused maps the crop is sampled from (the fused window
            holds the whole world plus 12 m on each side).
        lidar_azimuths: azimuth steps of the VLP-32C model per revolution (default 900 = 0.4°,
            28,800 rays: half the simulator's default, still ~10 returns per 0.5 m crop cell at
            16 m; the LiDAR ray cast is the largest part of a step).
        obs_spec, action_space, rewards: the critic's observation spec, action box and the
            paper's reward weights (:mod:`learned`).
    """

    scenario: str = "urban"
    procedural: str | None = None
    action_period_s: float = 1.0
    time_limit_s: float | None = None
    map_resolution_m: float = 0.5
    lidar_azimuths: int = 900
    obs_spec: ObservationSpec = field(default_factory=ObservationSpec)
    action_space: ActionSpace = field(default_factory=ActionSpace)
    rewards: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        V.check_fields(self, action_period_s=V.positive, map_resolution_m=V.positive,
                       lidar_azimuths=V.positive_int)
        if self.time_limit_s is not None:
            V.positive("CovertNavConfig", "time_limit_s", self.time_limit_s)
        if not isinstance(self.scenario, str) or not self.scenario:
            raise ConfigError(f"CovertNavConfig.scenario must be a scenario name or path, got {self.scenario!r}")
        if self.procedural is not None:
            from encomp.sim.generate import KINDS

            if self.procedural not in KINDS:
                raise ConfigError(f"CovertNavConfig.procedural must be one of {', '.join(KINDS)} or None, "
                                  f"got {self.procedural!r}")
        for name, typ in (("obs_spec", ObservationSpec), ("action_space", ActionSpace), ("rewards", RewardConfig)):
            if not isinstance(getattr(self, name), typ):
                raise ConfigError(f"CovertNavConfig.{name} must be a {typ.__name__}, got {getattr(self, name)!r}")


_COLORS = {"free": (235, 235, 230), "obstacle": (110, 110, 110), "cover": (60, 140, 70), "threat": (210, 40, 40),
           "range": (245, 200, 200), "path": (40, 90, 220), "robot": (20, 40, 160), "goal": (240, 190, 0)}


class CovertNavEnv(gym.Env):
    """The simulator as a gymnasium environment (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, config: CovertNavConfig | None = None, render_mode: str | None = None, **overrides):
        from dataclasses import replace

        cfg = config or CovertNavConfig()
        self.config = replace(cfg, **overrides) if overrides else cfg
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        from encomp.sim import LidarConfig, SimConfig, load_scenario

        self._sim_config = SimConfig(lidar=LidarConfig(n_azimuth=self.config.lidar_azimuths))
        self._n_sub = max(1, int(round(self.config.action_period_s / self._sim_config.dt_s)))
        if abs(self._n_sub * self._sim_config.dt_s - self.config.action_period_s) > 1e-9:
            raise ConfigError(f"CovertNavConfig.action_period_s must be a multiple of the simulator step "
                              f"{self._sim_config.dt_s} s, got {self.config.action_period_s!r}")
        self._fixed = None if self.config.procedural else load_scenario(self.config.scenario)
        self._world = None
        self._render_base = None
        sp, a = self.config.obs_spec, self.config.action_space
        n_ch = sp.n_cnn_channels
        hi = np.ones((n_ch, sp.crop_cells, sp.crop_cells), np.float32)
        for k, ch in enumerate(sp.map_channels):
            if ch == "height":
                hi[k] = sp.height_clip_m
        self.observation_space = spaces.Dict({
            "maps": spaces.Box(0.0, hi, dtype=np.float32),
            "goal": spaces.Box(-np.inf, np.inf, (3,), np.float32),
            "robot": spaces.Box(np.array([a.v_min_mps, -a.omega_max_radps], np.float32),
                                np.array([a.v_max_mps, a.omega_max_radps], np.float32), dtype=np.float32),
        })
        self.action_space = spaces.Box(np.array([a.v_min_mps, -a.omega_max_radps], np.float32),
                                       np.array([a.v_max_mps, a.omega_max_radps], np.float32), dtype=np.float32)
        self.metadata = dict(self.metadata, render_fps=max(1, int(round(1.0 / self.config.action_period_s))))
        self.sim = None

    # ------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        from encomp.sim import Simulator, World, generate

        if self.config.procedural:
            scn = generate(self.config.procedural, int(self.np_random.integers(2 ** 31)))
            self._world = World(scn)
            self._render_base = None
        else:
            scn = self._fixed
            if self._world is None:  # the geometry of a fixed scenario is built once
                self._world = World(scn)
        self.scenario = scn
        self.sim = Simulator(scn, seed=int(self.np_random.integers(2 ** 31)), config=self._sim_config,
                             world=self._world)
        self.goal = np.asarray(scn.goal_xy, dtype=np.float64)
        self.time_limit_s = float(self.config.time_limit_s or scn.time_limit_s)
        self._trail = [self.sim.pose.xy.copy()]
        self._nav_reset(scn)
        self._maps = self._build_maps(self.sim.last)
        self._done = False
        return self._observation(), self._info(self.sim.last, None, False)

    def step(self, action):
        if self.sim is None:
            raise InputError("step() before reset(): call reset() first")
        if self._done:
            raise InputError("step() after the episode ended (terminated or truncated): call reset() first")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise InputError(f"action must be 2 finite numbers (v m/s, ω rad/s), got {action!r}")
        clipped = self.config.action_space.clip(a)
        was_clipped = bool(np.any(clipped != a))
        v, w = float(clipped[0]), float(clipped[1])
        pose0, maps0, t0 = self.sim.pose, self._maps, self.sim.t_s
        st = self.sim.last
        for _ in range(self._n_sub):
            st = self.sim.step(v, w)
            self._trail.append(st.pose.xy.copy())
            if st.goal_reached or st.collided or st.detected or st.t_s >= self.time_limit_s - 1e-9:
                break
        elapsed = max(st.t_s - t0, self._sim_config.dt_s)
        terms = reward_terms(maps0, pose0, st.pose, (v, w), self.goal, elapsed, self.config.rewards)
        collision = terms.collision
        if st.collided and collision == 0.0:  # the map missed what the robot hit: the truth says so
            collision = -self.config.rewards.lambda_collision
        reward = terms.cover + terms.threat + terms.goal + collision
        terminated = bool(st.goal_reached or st.collided or st.detected)
        truncated = bool(not terminated and st.t_s >= self.time_limit_s - 1e-9)
        self._done = terminated or truncated
        self._maps = self._build_maps(st)
        info = self._info(st, {"cover": terms.cover, "threat": terms.threat, "goal": terms.goal,
                               "collision": collision}, was_clipped)
        return self._observation(), float(reward), terminated, truncated, info

    # ------------------------------------------------------------------ observation
    def _nav_reset(self, scn) -> None:
        """The Navigator's :class:`~encomp.navigation.MapBuilder` (as :class:`encomp.evaluation.collect.LogReplay`),
        its window holding the whole world."""
        from encomp.navigation import MapBuilder
        from encomp.navigator import NavigatorConfig
        from encomp.types import MissionContext

        x0, y0, x1, y1 = scn.bounds_m
        cfg = NavigatorConfig().with_overrides(map_size_m=max(x1 - x0, y1 - y0) + 24.0,
                                               map_resolution_m=self.config.map_resolution_m)
        self._cover_weight = cfg.cover_weight if cfg.planner == "encomp" else 0.0
        if getattr(self, "_map_builder", None) is None or self._map_builder.config != cfg.maps:
            self._map_builder = MapBuilder(cfg.maps)
        self._map_builder.reset(MissionContext.from_scenario(scn, self._sim_config.dt_s, 0))

    def _build_maps(self, st):
        """Fuse one scan at the true pose; the planning maps as the Navigator plans on them."""
        mb, pose = self._map_builder, self.sim.pose
        mb.add_scan(self.sim.scan(), pose)
        maps, _ = mb.planning_maps(st.t_s, pose, st.detections_xy, None, self._cover_weight)
        return maps

    def _observation(self) -> dict[str, np.ndarray]:
        sp = self.config.obs_spec
        pose = self.sim.pose
        crop = robot_centric_crop(self._maps, pose, sp)
        g = goal_vector(pose, self.goal)
        if sp.goal_channel:
            crop = np.concatenate([crop, goal_channel(g, sp)[None]], axis=0)
        hi = self.observation_space["maps"].high
        a = self.config.action_space
        robot = np.array([np.clip(self.sim.v, a.v_min_mps, a.v_max_mps),
                          np.clip(self.sim.omega, -a.omega_max_radps, a.omega_max_radps)], np.float32)
        return {"maps": np.clip(crop, 0.0, hi).astype(np.float32),
                "goal": np.array([g[0], g[1], math.hypot(g[0], g[1])], np.float32),
                "robot": robot}

    def _info(self, st, terms: dict | None, clipped: bool) -> dict[str, Any]:
        return {"t_s": float(st.t_s), "pose": st.pose.as_array(), "goal_reached": bool(st.goal_reached),
                "collided": bool(st.collided), "detected": bool(st.detected), "exposed": bool(st.exposed),
                "reward_terms": dict(terms) if terms is not None else {k: 0.0 for k in REWARD_TERM_NAMES},
                "action_clipped": bool(clipped), "scenario": self.scenario.name}

    # ------------------------------------------------------------------ render
    def render(self):
        if self.render_mode != "rgb_array" or self.sim is None:
            return None
        from encomp.sim import COVER_KINDS
        from encomp.sim.footprints import objects_clearance

        scn = self.scenario
        x0, y0, x1, y1 = scn.bounds_m
        res = 0.5
        grid = GridSpec.from_bounds(x0, y0, x1, y1, res)
        if self._render_base is None:
            img = np.empty(grid.shape + (3,), np.uint8)
            img[:] = _COLORS["free"]
            if scn.objects:  # one sample per cell centre: a picture, not a measurement
                X, Y = grid.cell_centers()
                d, k = objects_clearance(scn.objects, np.column_stack([X.ravel(), Y.ravel()]))
                cover = np.array([o.kind in COVER_KINDS for o in scn.objects])[np.maximum(k, 0)]
                hit = (d <= 0.0) & (k >= 0)
                img.reshape(-1, 3)[hit & ~cover] = _COLORS["obstacle"]
                img.reshape(-1, 3)[hit & cover] = _COLORS["cover"]
            self._render_base = img
        img = self._render_base.copy()
        X, Y = grid.cell_centers()
        for xy, th in zip(self.sim.threat_states()[0], scn.threats):
            d = np.hypot(X - xy[0], Y - xy[1])
            ring = np.abs(d - th.range_m) < res
            img[ring] = _COLORS["range"]
            img[d <= 1.5] = _COLORS["threat"]
        trail = np.asarray(self._trail)
        ij = grid.world_to_cell(trail)
        ij = ij[grid.in_bounds(ij)]
        img[ij[:, 0], ij[:, 1]] = _COLORS["path"]
        img[np.hypot(X - self.goal[0], Y - self.goal[1]) <= max(scn.goal_tolerance_m, 1.0)] = _COLORS["goal"]
        p = self.sim.pose
        img[np.hypot(X - p.x_m, Y - p.y_m) <= 1.0] = _COLORS["robot"]
        # array [i, j] has i along x: transpose and flip so north is up in the image
        return np.ascontiguousarray(np.flipud(img.transpose(1, 0, 2)))

    def close(self) -> None:
        self.sim = None
