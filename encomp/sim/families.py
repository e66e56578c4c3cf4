"""Scenario families: seeded procedural worlds, each a different shape of the covert
navigation problem, each with a verified hidden route (simulator layer).

``generate_family(family, seed)`` draws one world from a ``numpy.random.Generator``
seeded by ``(seed, family)``: the same seed gives the same world, bit for bit (and the
same TOML text through :func:`~encomp.sim.scenario_to_toml`). A world is named
``<family>-<seed>`` (``street-grid-patrol-1003``). Coordinates are world metres (x east,
y north, the world ``[0, size] x [0, size]``), headings degrees counter-clockwise from east.

Families (sizes in m, speeds in m/s, angles in degrees, densities per hectare, i.e. per
100 m x 100 m; ``a-b``: drawn uniformly per world). The parameters in the table are
fields of the family's frozen config in :data:`FAMILY_CONFIGS` (change one with
``dataclasses.replace`` and pass it as ``config``); the layout's geometry otherwise
(margins, piece lengths, car sizes, ...) is fixed in its builder below:

=================== ============================================== ============================================ =====
family              layout (objects)                               threats (eye height; range; FOV; speed)      limit
=================== ============================================== ============================================ =====
street-grid-patrol  a grid of 4-5 x 4-5 blocks, one building each  2 watchers at the ends of streets the route  400 s
                    (6-16 high), streets 8-10 wide, parked cars     crosses, looking down them (1.7; 100-130;
                    (p 0.3 per street), a barricade (2.2-3.0 high)  60-90); 1 patrol on 1-2 blocks of a cross
                    across each watched street between the watcher  street the route crosses (1.7; 40-60; 120;
                    and the crossing; start and goal on opposite    0.8-1.4), a barricade between
                    corners (the grid crossed diagonally)
multi-side          a corridor from west to east bowing 30-45 to   observers on both flanks of the straight     300 s
                    one side (2-4 bends), lined on both sides by    line (the one the corridor bows to beyond
                    walls, sheds and buildings (doors with screen   the corridor), and 1-2 ahead of the goal /
                    walls, p 0.15); the straight line crosses open  behind the start, off its axis: 3-4 in all
                    ground; clutter 1 building, 2 walls, 8 trees,   (1.7; 50-75; 120-240), facing the straight
                    6 bushes, 4 rocks /ha                           line
elevated            1-2 observers on slim towers or (p 0.4) at a   the elevated ones (8-15; 60-90; 360 on a     300 s
                    roof corner, each ringed by 6-9 buildings       tower, 200-270 on a roof); 0-1 ground
                    (6-18 high) 14-22 away; clutter 8 low walls     watcher (1.7; 50-70; 120-200)
                    (seen over), 15 trees, 6 bushes /ha
terrain             a ridge of explicit Gaussian hills (crest      1-2 watchers on knolls (2-5 high) beyond     300 s
                    4-6 high, sigma 12-16) from north of the start  the ridge (1.7; 80-110; 360 or 200); with
                    to north of the goal, bowing 20-35 south; with  the valley one more beyond the second ridge
                    p 0.5 a second ridge south of it (a valley
                    between); 2-4 random hills (<= 1.5); few
                    objects: 4 rocks, 4 bushes, 3 trees /ha
forest-patrol       110-160 trees, 40 bushes, 12 rocks /ha on      2-3 patrols on loops of 3-4 waypoints 10-25  400 s
                    random hills (6-12, 1-3 high)                  from a centre (1.7; 30-45; 120; 0.6-1.2);
                                                                   0-1 static (1.7; 30-45; 360)
open-timing         open ground (4 rocks, 4 bushes, 2 trees /ha);  1 patrol walking a line across the world,    400 s
                    two sheds (10-16 x 4-6, 2.5-4 high) 2.5-3.5     between the sheds (1.7; 30-40; 120;
                    either side of the patrol's line               0.8-1.2)
goal-near-observer  the goal 6-12 from an observer, behind a wall  the observer (1.7; 40-60; 120-200) facing    300 s
                    (2.0-2.8 high, p 0.5) or behind its back;       the goal over the wall, or away from it;
                    clutter 5 buildings, 6 walls, 25 trees, 15      1-2 more watchers (1.7; 50-70; 120-360)
                    bushes, 5 rocks /ha
regression          the bundled ``forest``, ``mixed``, ``urban`` as they are (world 0, 1, 2 of the family)
=================== ============================================== ============================================ =====

All generated worlds are 120 m square (``size_m``); every threat detects in 2-3 s
(``detection_time_s``); start and goal are 1.5 m or more from every object, ground
threats 1 m or more.

The hidden route, ``[reference] covert_route`` (its interior waypoints: the route is
start -> covert_route -> goal, as in the bundled scenarios), is checked with the
simulator's own truth before a world is returned (:func:`check_route`), else the family
draws again (up to ``max_draws`` layouts, several threat draws each):

* it stays inside the bounds and :data:`ROUTE_CLEARANCE_M` from every object footprint
  (sampled every 0.1 m), on terrain no steeper than :data:`MAX_ROUTE_SLOPE_DEG`;
* no threat sees it: :meth:`~encomp.sim.Simulator.sight_truth_many` (true 3-D line of
  sight to the robot's five body points, range, field of view), every 0.25 m of the route
  and of its copies shifted 0.3 m to either side (:data:`ROUTE_TUBE_M`), the body heading
  along the route and across it, at every :data:`VERIFY_DT_S` of the longest patrol loop
  (patrols are periodic: the route is hidden at all times, up to that sampling, so a
  robot may drive it at any speed and stop anywhere on it);
* except in ``open-timing``, where no route is hidden at all times (checked: the search
  below finds none). Its route has two timed legs (:attr:`FamilyWorld.timed_legs`):
  start -> a wait point behind the first shed, and the wait point -> around the sheds
  across the patrol's line -> goal. A robot that leaves the start, then the wait point,
  at a time in the leg's window (:attr:`FamilyWorld.windows_s`, modulo the patrol's
  period, ``min_window_s`` long or more) and drives the leg at :data:`REF_SPEED_MPS` is
  never seen; the start and the wait point are hidden at all times, at any heading. The
  scenario's description names the wait point and the windows.

How a world is built: the family lays out objects around the intended shape (a street
grid with barricades, a lined corridor, a bowed ridge, sheds beside a patrol line, ...)
and places the threats; the route is the shortest one on a 1 m grid through cells 0.8 m
or more from every object that no threat sees at any time (patrols every 0.5 m of their
loops), one cell of margin around every seen cell; shortened along straight lines inside
that set, then checked as above. It is a reference (a hidden route exists, and one this
long), not the shortest hidden route. A world is rejected as too easy when the shortest
collision-free route on the same grid is seen on less than ``min_shortest_exposure`` of
its samples by a robot driving it at 1 m/s from t = 0 (and, in ``multi-side``, when the
hidden route is not 1.1 times as long as that one or longer: ``min_detour``), and as too
long when the hidden route at 1 m/s would take more than 60 % of the time limit.

Splits (:data:`SPLITS`): the ``dev`` split is world seeds 0-99 (tuning, design choices),
the ``report`` split world seeds 1000-1099 (reported figures only). The same ranges give
the episode seeds of a suite (``dev``: 0, 1, ...; ``report``: 1000, 1001, ...), so the
``regression`` family, whose three worlds are fixed, differs between the splits in its
episode seeds only.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from encomp.errors import ConfigError, InputError, ScenarioError
from encomp.geometry import Pose2
from encomp.grid import GridSpec
from encomp.sim.generate import building as _building, bush as _bush, place as _place
from encomp.sim.generate import rock as _rock, tree as _tree, wall as _wall
from encomp.sim.footprints import footprint_arrays, objects_clearance
from encomp.sim.scenario import ObjectSpec, Scenario, Terrain, ThreatSpec, load_scenario
from encomp.sim.simulator import Simulator
from encomp.sim.world import World

__all__ = [
    "FAMILY_NAMES", "REGRESSION_WORLDS", "SPLITS", "FAMILY_CONFIGS", "FamilyConfig", "StreetGridConfig",
    "MultiSideConfig", "ElevatedConfig", "TerrainConfig", "ForestPatrolConfig", "OpenTimingConfig",
    "GoalNearObserverConfig", "FamilyWorld", "RouteCheck", "generate_family", "family_world", "check_route",
    "timed_leg_exposure", "seen_at_any_time", "check_family", "check_world_seed", "split_seeds", "suite_worlds",
    "world_name", "ROUTE_CLEARANCE_M", "ROUTE_STEP_M", "ROUTE_TUBE_M", "VERIFY_DT_S", "REF_SPEED_MPS", "MAX_ROUTE_SLOPE_DEG",
]

FAMILY_NAMES = ("street-grid-patrol", "multi-side", "elevated", "terrain", "forest-patrol", "open-timing",
                "goal-near-observer", "regression")
#: the worlds of the ``regression`` family: the bundled scenarios, world k = name k
REGRESSION_WORLDS = ("forest", "mixed", "urban")
#: world seeds (and episode seeds) of each split; disjoint
SPLITS = {"dev": range(0, 100), "report": range(1000, 1100)}

#: clearance (m) the hidden route keeps from every object footprint
ROUTE_CLEARANCE_M = 0.5
#: time step (s) at which moving threats are sampled when a route is checked
VERIFY_DT_S = 0.5
#: spacing (m) of the samples along a checked route
ROUTE_STEP_M = 0.25
#: the checked route's copies lie this far (m) to either side of it (the robot tracks it within that)
ROUTE_TUBE_M = 0.3
#: speed (m/s) of the reference robot: the timed leg of ``open-timing``, the hardness check
REF_SPEED_MPS = 1.0
#: steepest terrain slope (degrees) along the hidden route (perception's traversability limit is 25)
MAX_ROUTE_SLOPE_DEG = 18.0

_GRID_M = 1.0  # route search grid
_CELL_CLEARANCE_M = 0.8  # a search cell's centre from every object
_EDGE_CLEARANCE_M = 0.55  # the middle of a search step from every object
_SHORTCUT_CLEARANCE_M = 0.6  # a shortened segment from every object
_ROBOT_HEIGHT_M = 0.6  # target height of the search's sight (the robot's sensor, its highest point)
_MASK_STEP_M = 0.5  # patrols sampled every this many m of their loops in the search
_FREE_M = 1.5  # start and goal from every object
_MAX_ROUTE_TIME_SHARE = 0.6  # the hidden route at 1 m/s takes at most this share of the time limit
_GROUND_EYE_M = 3.0  # a threat with its eye this low stands on the ground: 1 m or more from every object


# ----------------------------------------------------------------------------- configs
Range = tuple[float, float]


@dataclass(frozen=True)
class FamilyConfig:
    """What every family has. ``(lo, hi)`` fields are drawn uniformly per world.

    Attributes:
        size_m: edge of the square world, m.
        time_limit_s: the scenario's time limit, s.
        detection_time_s: each threat's time in sight to detect, s.
        min_shortest_exposure: least share of the shortest collision-free route a threat
            sees (a world where going straight is safe is rejected as too easy).
        min_detour: least length of the hidden route over that of the shortest one (a world
            whose hidden route is about as short is rejected: a planner minimizing length
            would find it).
        max_draws: layouts drawn before the family gives up (a :class:`ScenarioError`).
    """

    size_m: float = 120.0
    time_limit_s: float = 300.0
    detection_time_s: Range = (2.0, 3.0)
    min_shortest_exposure: float = 0.15
    min_detour: float = 1.0
    max_draws: int = 40

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                ok = (len(v) == 2 and all(not isinstance(x, bool) and isinstance(x, (int, float))
                                          and math.isfinite(x) and x >= 0 for x in v) and v[0] <= v[1])
                if not ok:
                    raise ConfigError(f"{owner}.{f.name} must be a (lo, hi) pair of finite numbers, "
                                      f"0 <= lo <= hi, got {v!r}")
                if f.name.endswith("_deg") and v[1] > 360:
                    raise ConfigError(f"{owner}.{f.name} must lie in [0, 360], got {v!r}")
            elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ConfigError(f"{owner}.{f.name} must be a finite number >= 0, got {v!r}")
            elif f.name.endswith("_prob") and v > 1:
                raise ConfigError(f"{owner}.{f.name} must lie in [0, 1], got {v!r}")
        if self.size_m < 60:
            raise ConfigError(f"{owner}.size_m must be >= 60, got {self.size_m!r}")
        if self.time_limit_s <= 0:
            raise ConfigError(f"{owner}.time_limit_s must be > 0, got {self.time_limit_s!r}")
        if isinstance(self.max_draws, bool) or not isinstance(self.max_draws, int) or self.max_draws < 1:
            raise ConfigError(f"{owner}.max_draws must be an int >= 1, got {self.max_draws!r}")


@dataclass(frozen=True)
class StreetGridConfig(FamilyConfig):
    """``street-grid-patrol``: ``blocks`` per side (ints), street widths, building heights,
    the watchers down avenues and the patrol on a cross street (see the module table)."""

    blocks: tuple[int, int] = (4, 5)
    street_m: Range = (8.0, 10.0)
    building_height_m: Range = (6.0, 16.0)
    time_limit_s: float = 400.0
    n_watchers: int = 2
    watcher_range_m: Range = (100.0, 130.0)
    watcher_fov_deg: Range = (60.0, 90.0)
    patrol_blocks: tuple[int, int] = (1, 2)
    patrol_speed_mps: Range = (0.8, 1.4)
    patrol_range_m: Range = (40.0, 60.0)
    patrol_fov_deg: Range = (120.0, 120.0)
    barricade_height_m: Range = (2.2, 3.0)
    car_prob: float = 0.3


@dataclass(frozen=True)
class MultiSideConfig(FamilyConfig):
    """``multi-side``: a lined corridor and observers on several sides."""

    n_observers: tuple[int, int] = (3, 4)
    observer_range_m: Range = (50.0, 75.0)
    observer_fov_deg: Range = (120.0, 240.0)
    min_detour: float = 1.1
    n_bends: tuple[int, int] = (2, 4)
    bow_m: Range = (30.0, 45.0)
    jitter_m: float = 5.0
    cover_offset_m: Range = (2.5, 4.0)
    door_prob: float = 0.15
    door_m: Range = (2.0, 3.0)
    screen_gap_m: float = 2.5
    buildings_per_ha: float = 1.0
    walls_per_ha: float = 2.0
    trees_per_ha: float = 8.0
    bushes_per_ha: float = 6.0
    rocks_per_ha: float = 4.0


@dataclass(frozen=True)
class ElevatedConfig(FamilyConfig):
    """``elevated``: observers on towers or rooftops, seeing over walls."""

    n_towers: tuple[int, int] = (1, 2)
    eye_height_m: Range = (8.0, 15.0)
    tower_range_m: Range = (60.0, 90.0)
    rooftop_prob: float = 0.4
    rooftop_fov_deg: Range = (200.0, 270.0)
    ring_buildings: tuple[int, int] = (6, 9)
    ring_radius_m: Range = (14.0, 22.0)
    building_height_m: Range = (6.0, 18.0)
    n_ground_watchers: tuple[int, int] = (0, 1)
    ground_range_m: Range = (50.0, 70.0)
    ground_fov_deg: Range = (120.0, 200.0)
    walls_per_ha: float = 8.0
    trees_per_ha: float = 15.0
    bushes_per_ha: float = 6.0


@dataclass(frozen=True)
class TerrainConfig(FamilyConfig):
    """``terrain``: ridges and a valley from explicit hills; few objects."""

    ridge_height_m: Range = (4.0, 6.0)
    ridge_sigma_m: Range = (12.0, 16.0)
    bow_m: Range = (20.0, 35.0)
    valley_prob: float = 0.5
    n_watchers: tuple[int, int] = (1, 2)
    watcher_range_m: Range = (80.0, 110.0)
    knoll_height_m: Range = (2.0, 5.0)
    rocks_per_ha: float = 4.0
    bushes_per_ha: float = 4.0
    trees_per_ha: float = 3.0


@dataclass(frozen=True)
class ForestPatrolConfig(FamilyConfig):
    """``forest-patrol``: dense forest on hills, patrols on loops."""

    time_limit_s: float = 400.0
    trees_per_ha: Range = (110.0, 160.0)
    bushes_per_ha: float = 40.0
    rocks_per_ha: float = 12.0
    hill_amplitude_m: Range = (1.0, 3.0)
    n_patrols: tuple[int, int] = (2, 3)
    patrol_waypoints: tuple[int, int] = (3, 4)
    patrol_speed_mps: Range = (0.6, 1.2)
    patrol_range_m: Range = (30.0, 45.0)
    patrol_fov_deg: Range = (120.0, 120.0)
    n_static: tuple[int, int] = (0, 1)


@dataclass(frozen=True)
class OpenTimingConfig(FamilyConfig):
    """``open-timing``: open ground, a patrol across it, sheds to wait behind."""

    time_limit_s: float = 400.0
    min_shortest_exposure: float = 0.1
    patrol_speed_mps: Range = (0.8, 1.2)
    patrol_range_m: Range = (30.0, 40.0)
    patrol_fov_deg: Range = (120.0, 120.0)
    shed_length_m: Range = (10.0, 16.0)
    shed_depth_m: Range = (4.0, 6.0)
    shed_height_m: Range = (2.5, 4.0)
    shed_gap_m: Range = (2.5, 3.5)
    min_window_s: float = 4.0
    rocks_per_ha: float = 4.0
    bushes_per_ha: float = 4.0
    trees_per_ha: float = 2.0


@dataclass(frozen=True)
class GoalNearObserverConfig(FamilyConfig):
    """``goal-near-observer``: the goal a few metres from an observer, hidden from it."""

    goal_distance_m: Range = (6.0, 12.0)
    observer_range_m: Range = (40.0, 60.0)
    observer_fov_deg: Range = (120.0, 200.0)
    wall_prob: float = 0.5
    wall_height_m: Range = (2.0, 2.8)
    n_other_watchers: tuple[int, int] = (1, 2)
    watcher_range_m: Range = (50.0, 70.0)
    watcher_fov_deg: Range = (120.0, 360.0)
    buildings_per_ha: float = 5.0
    walls_per_ha: float = 6.0
    trees_per_ha: float = 25.0
    bushes_per_ha: float = 15.0
    rocks_per_ha: float = 5.0


#: the default (frozen) config of every generated family
FAMILY_CONFIGS: dict[str, FamilyConfig] = {
    "street-grid-patrol": StreetGridConfig(), "multi-side": MultiSideConfig(), "elevated": ElevatedConfig(),
    "terrain": TerrainConfig(), "forest-patrol": ForestPatrolConfig(), "open-timing": OpenTimingConfig(),
    "goal-near-observer": GoalNearObserverConfig(),
}


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class RouteCheck:
    """A route checked against the simulator's truth.

    Attributes:
        length_m: length of start → covert_route → goal, m.
        min_clearance_m: least distance to an object footprint along it (sampled every 0.1 m), m.
        in_bounds: every sample inside the world bounds.
        seen: ``(K,)`` bool per sample (every :data:`ROUTE_STEP_M`): some threat sees it (or one of
            its copies) at some checked time.
        times_s: the times checked (one, 0, when every threat is static).
    """

    length_m: float
    min_clearance_m: float
    in_bounds: bool
    seen: np.ndarray
    times_s: np.ndarray

    @property
    def collision_free(self) -> bool:
        return self.in_bounds and self.min_clearance_m >= ROUTE_CLEARANCE_M

    @property
    def seen_share(self) -> float:
        return float(self.seen.mean()) if len(self.seen) else 0.0

    @property
    def hidden(self) -> bool:
        return not bool(self.seen.any())


@dataclass(frozen=True)
class FamilyWorld:
    """A generated world and what its generator knows of it.

    Attributes:
        scenario: the world.
        family, seed: what drew it.
        draws: layouts drawn until one passed (1 = the first).
        shortest_exposure: share of the shortest collision-free route seen at 1 m/s from t = 0.
        timed_legs: ``open-timing``: the legs ``(i, j)`` (vertex indices of start → covert_route →
            goal) hidden only when the robot leaves vertex ``i`` in a window; the robot may wait
            at every vertex ``i`` (hidden there at all times, any heading). None elsewhere.
        windows_s: per timed leg, the departure windows ``(t0, t1)`` (s, modulo ``period_s``) in
            which a robot driving the leg at :data:`REF_SPEED_MPS` is never seen (``t1`` beyond
            ``period_s``: the window wraps).
        period_s: the patrol's period, s (0 when the route is hidden at all times).
        rejected: ``(reason, count)`` of the draws rejected before this one.
    """

    scenario: Scenario
    family: str
    seed: int
    draws: int
    shortest_exposure: float
    timed_legs: tuple[tuple[int, int], ...] | None = None
    windows_s: tuple[tuple[tuple[float, float], ...], ...] = ()
    period_s: float = 0.0
    rejected: tuple[tuple[str, int], ...] = ()


@dataclass
class _Layout:
    """A family's draft: the world without threats, and how to draw its threats."""

    bounds: tuple[float, float, float, float]
    terrain: Terrain
    objects: list
    start: tuple[float, float]
    goal: tuple[float, float]
    description: str
    threats: object  # callable rng -> tuple[ThreatSpec, ...] | None
    threat_draws: int = 4
    timed: list | None = None  # open-timing: [wait point, ..., hide point]


# ----------------------------------------------------------------------------- public API
def world_name(family: str, seed: int) -> str:
    """The scenario name of world ``seed`` of ``family`` (``terrain-1003``; a bundled name for
    ``regression``)."""
    check_family(family)
    seed = check_world_seed(family, seed)
    return REGRESSION_WORLDS[seed] if family == "regression" else f"{family}-{seed}"


def check_family(family, arg: str = "family") -> str:
    """``family`` if it is one of :data:`FAMILY_NAMES`, else an :class:`InputError` naming ``arg``,
    the value and the known names."""
    if not isinstance(family, str) or family not in FAMILY_NAMES:
        raise InputError(f"{arg}: unknown family {family!r} (known: {', '.join(FAMILY_NAMES)})")
    return family


def check_world_seed(family: str, seed, arg: str = "seed") -> int:
    """``seed`` as an int if it is a world of ``family`` (an int >= 0; ``regression``: 0, 1 or 2),
    else an :class:`InputError` naming ``arg`` and the value."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"{arg} must be an int >= 0, got {seed!r}")
    if family == "regression" and seed >= len(REGRESSION_WORLDS):
        raise InputError(f"{arg}: the regression family has worlds 0..{len(REGRESSION_WORLDS) - 1} "
                         f"({', '.join(REGRESSION_WORLDS)}), got {seed}")
    return int(seed)


def generate_family(family: str, seed: int, config: FamilyConfig | None = None) -> Scenario:
    """World ``seed`` of ``family`` (see the module docstring), deterministic in both.

    ``config``: the family's :class:`FamilyConfig` subclass (default :data:`FAMILY_CONFIGS`).
    Raises :class:`InputError` for an unknown family, a bad seed or a config of another
    family; :class:`ScenarioError` when no draw passed in ``config.max_draws``."""
    return family_world(family, seed, config).scenario


def family_world(family: str, seed: int, config: FamilyConfig | None = None) -> FamilyWorld:
    """:func:`generate_family` with what the generator knows (:class:`FamilyWorld`)."""
    check_family(family)
    seed = check_world_seed(family, seed)
    if family == "regression":
        if config is not None:
            raise InputError("config: the regression family has no config (its worlds are the bundled files)")
        scn = load_scenario(REGRESSION_WORLDS[seed])
        return FamilyWorld(scn, family, seed, draws=1, shortest_exposure=float("nan"))
    cfg = FAMILY_CONFIGS[family] if config is None else config
    if type(cfg) is not type(FAMILY_CONFIGS[family]):
        raise InputError(f"config: family {family!r} takes a {type(FAMILY_CONFIGS[family]).__name__}, "
                         f"got {type(cfg).__name__}")
    rng = np.random.default_rng([seed, FAMILY_NAMES.index(family), 104729])
    build = _BUILDERS[family]
    tally: dict[str, int] = {}
    for draw in range(1, cfg.max_draws + 1):
        lay = build(rng, cfg)
        if lay is None:
            tally["no layout"] = tally.get("no layout", 0) + 1
            continue
        out = _finish(lay, family, seed, cfg, rng, draw, tally)
        if out is not None:
            return out
    raise ScenarioError(world_name(family, seed), "<generate>",
                        f"no world with a verified hidden route in {cfg.max_draws} draws (rejected: "
                        f"{', '.join(f'{k}: {v}' for k, v in sorted(tally.items()))}; config {cfg!r})")


def split_seeds(suite: str, n: int, arg: str = "suite") -> list[int]:
    """The first ``n`` seeds of split ``suite`` (``dev`` or ``report``, :data:`SPLITS`)."""
    if suite not in SPLITS:
        raise InputError(f"{arg}: unknown split {suite!r} (known: {', '.join(SPLITS)})")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= len(SPLITS[suite]):
        raise InputError(f"the number of seeds of split {suite!r} must be an int in [1, {len(SPLITS[suite])}], "
                         f"got {n!r}")
    return list(SPLITS[suite][:n])


def suite_worlds(suite: str, families, n_worlds: int, arg: str = "families") -> list[tuple[str, int]]:
    """``(family, world seed)`` of a suite: the first ``n_worlds`` seeds of split ``suite`` per
    family (``regression``: its first ``min(n_worlds, 3)`` worlds, 0, 1, 2, in both splits).
    Nothing is generated; an unknown family is an :class:`InputError` naming ``arg``."""
    families = [families] if isinstance(families, str) else list(families)
    if not families:
        raise InputError(f"{arg}: give at least one family (known: {', '.join(FAMILY_NAMES)})")
    for f in families:
        check_family(f, arg)
    seeds = split_seeds(suite, n_worlds, arg="suite")
    out = []
    for f in dict.fromkeys(families):
        out += [(f, k) for k in range(min(n_worlds, len(REGRESSION_WORLDS)))] if f == "regression" else \
               [(f, s) for s in seeds]
    return out


def check_route(scenario: Scenario, sim: Simulator | None = None, route=None,
                times_s: np.ndarray | None = None) -> RouteCheck:
    """Check ``route`` (default: the scenario's ``covert_route``; interior waypoints, the
    polyline is start -> route -> goal) with the simulator's truth: clearance every 0.1 m;
    sight (:meth:`Simulator.sight_truth_many`) every :data:`ROUTE_STEP_M` of the route and of
    its copies shifted :data:`ROUTE_TUBE_M` to either side, the body heading along the route
    and across it, at ``times_s`` (default: every :data:`VERIFY_DT_S` over the longest patrol
    period; ``[0]`` when no threat moves). A sample is seen when any of its copies is."""
    sim = sim or Simulator(scenario)
    poly = _polyline(scenario, scenario.covert_route if route is None else route)
    fine = _resample(poly, 0.1)
    x0, y0, x1, y1 = scenario.bounds_m
    inb = bool(((fine[:, 0] >= x0) & (fine[:, 0] <= x1) & (fine[:, 1] >= y0) & (fine[:, 1] <= y1)).all())
    clear = float(sim.world.clearance(fine).min()) if scenario.objects else math.inf
    times = _check_times(scenario) if times_s is None else np.asarray(times_s, dtype=float)
    tube = _tube_poses(poly, ROUTE_STEP_M)
    k, v = tube.shape[:2]
    seen = _seen_static_and_moving(scenario, sim, tube.reshape(-1, 3), times).reshape(k, v).any(axis=1)
    return RouteCheck(_length(poly), clear, inb, seen, times)


def _seen_static_and_moving(scn, sim, poses, times) -> np.ndarray:
    """Per pose: seen by a static threat (tested once) or by a moving one at one of ``times``."""
    static = [k for k, t in enumerate(scn.threats) if t.is_static]
    moving = [k for k, t in enumerate(scn.threats) if not t.is_static]
    seen = np.zeros(len(poses), dtype=bool)
    if static:
        seen |= sim.sight_truth_many(poses, 0.0, threats=static).any(axis=1)
    if moving:
        seen |= sim.sight_truth_many(poses, times, threats=moving).any(axis=(0, 2))
    return seen


def timed_leg_exposure(scenario: Scenario, leg_xy, departures_s, sim: Simulator | None = None,
                       speed_mps: float = REF_SPEED_MPS) -> np.ndarray:
    """Per departure time (s), whether some threat sees a robot that leaves ``leg_xy[0]`` then
    and drives the polyline ``leg_xy`` at ``speed_mps`` (samples every ``0.5 * speed_mps`` m,
    each at the time the robot is there, :meth:`Simulator.sight_truth_many`; with the copies of
    :func:`check_route`)."""
    sim = sim or Simulator(scenario)
    tube = _tube_poses(np.asarray(leg_xy, dtype=float), 0.5 * speed_mps)
    n, v = tube.shape[:2]
    dep = np.asarray(departures_s, dtype=float)
    # the k-th sample is reached 0.5 k s after departure: departures on the 0.5 s grid share times
    steps = np.round(dep / 0.5).astype(np.int64)
    if not np.allclose(steps * 0.5, dep):
        raise InputError("departures_s must be multiples of 0.5 s")
    t_all = 0.5 * np.arange(steps.min(), steps.max() + n)
    s = sim.sight_truth_many(tube.reshape(-1, 3), t_all).any(axis=2).reshape(len(t_all), n, v).any(axis=2)
    idx = steps[:, None] - steps.min() + np.arange(n)[None]
    return s[idx, np.arange(n)[None]].any(axis=1)


def seen_at_any_time(sim: Simulator) -> tuple[GridSpec, np.ndarray]:
    """The cells of a 1 m grid over the world that some threat of ``sim`` sees at some time
    (the robot's sensor height above the terrain; patrols sampled every 0.5 m of their
    loops; cells within 0.8 m of an object are not tested and come out False): the map the
    route search avoids. Returns ``(grid, seen)``, ``seen`` of ``grid.shape``."""
    search = _Search(sim)
    return search.grid, search.seen_cells()


# ----------------------------------------------------------------------------- route machinery
def _polyline(scn: Scenario, route) -> np.ndarray:
    pts = [tuple(scn.start.xy)] + [tuple(p) for p in route] + [tuple(scn.goal_xy)]
    return np.asarray(pts, dtype=float)


def _length(poly: np.ndarray) -> float:
    return float(np.hypot(*np.diff(poly, axis=0).T).sum()) if len(poly) > 1 else 0.0


def _resample(poly: np.ndarray, step_m: float) -> np.ndarray:
    """Points every ``step_m`` of arc length along ``poly`` (both ends included)."""
    seg = np.hypot(*np.diff(poly, axis=0).T) if len(poly) > 1 else np.zeros(0)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.append(np.arange(0.0, s[-1], step_m), s[-1])
    return np.column_stack([np.interp(q, s, poly[:, 0]), np.interp(q, s, poly[:, 1])])


def _poses(poly: np.ndarray, step_m: float) -> np.ndarray:
    """``(K, 3)`` poses every ``step_m`` along ``poly``, heading along it."""
    p = _resample(poly, step_m)
    if len(p) == 1:
        return np.column_stack([p, [0.0]])
    d = np.diff(p, axis=0)
    d = np.vstack([d, d[-1:]])
    return np.column_stack([p, np.arctan2(d[:, 1], d[:, 0])])


def _tube_poses(poly: np.ndarray, step_m: float) -> np.ndarray:
    """``(K, 6, 3)`` poses every ``step_m`` along ``poly``: on it and :data:`ROUTE_TUBE_M` to either
    side, each heading along the route and across it."""
    p = _poses(poly, step_m)
    nrm = np.column_stack([-np.sin(p[:, 2]), np.cos(p[:, 2])])
    out = []
    for off in (0.0, -ROUTE_TUBE_M, ROUTE_TUBE_M):
        for turn in (0.0, 0.5 * math.pi):
            out.append(np.column_stack([p[:, :2] + off * nrm, p[:, 2] + turn]))
    return np.stack(out, axis=1)


def _period(th: ThreatSpec) -> float:
    if th.is_static:
        return 0.0
    wp = np.asarray(th.waypoints, dtype=float)
    loop = np.vstack([wp, wp[:1]])
    return float(np.hypot(*np.diff(loop, axis=0).T).sum() / th.speed_mps)


def _check_times(scn: Scenario) -> np.ndarray:
    p = max((_period(t) for t in scn.threats), default=0.0)
    return np.arange(0.0, p, VERIFY_DT_S) if p > 0 else np.zeros(1)


class _Search:
    """The route search on a 1 m grid of one world (cells, clearances, sight over time)."""

    def __init__(self, sim: Simulator):
        self.sim = sim
        scn = sim.scenario
        x0, y0, x1, y1 = scn.bounds_m
        self.grid = g = GridSpec.from_bounds(x0, y0, x1, y1, _GRID_M)
        # clearance every half cell: centres at odd, step middles at even indices
        xs = x0 + 0.5 * _GRID_M * np.arange(1, 2 * g.nx + 1)
        ys = y0 + 0.5 * _GRID_M * np.arange(1, 2 * g.ny + 1)
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        pts = np.column_stack([X.ravel(), Y.ravel()])
        c = np.full(len(pts), np.inf)
        if scn.objects:
            for k in range(0, len(pts), 16384):
                c[k:k + 16384] = sim.world.clearance(pts[k:k + 16384])
        self.half_clear = c.reshape(X.shape)
        cx, cy = g.cell_centers()
        inb = (cx >= x0 + 1.0) & (cx <= x1 - 1.0) & (cy >= y0 + 1.0) & (cy <= y1 - 1.0)
        self.free = (self.half_clear[0::2, 0::2] >= _CELL_CLEARANCE_M) & inb
        self.centers = np.stack([cx, cy], axis=-1)

    def with_threats(self, sim: Simulator) -> "_Search":
        """This search (same world, grid and clearances) for ``sim``'s threats."""
        other = object.__new__(_Search)
        other.__dict__.update(self.__dict__)
        other.sim = sim
        return other

    def seen_cells(self) -> np.ndarray:
        """Cells (``grid.shape`` bool) some threat sees at some time (patrols every 0.5 m of
        their loops), the target at the robot's height; only free cells are tested."""
        sim, scn = self.sim, self.sim.scenario
        idx = np.flatnonzero(self.free.ravel())
        xy = self.centers.reshape(-1, 2)[idx]
        tg = np.column_stack([xy, sim.world.terrain_height(xy) + _ROBOT_HEIGHT_M])
        seen = np.zeros(len(idx), dtype=bool)
        for th in scn.threats:
            times = [0.0] if th.is_static else np.arange(0.0, _period(th), _MASK_STEP_M / th.speed_mps)
            half = math.radians(th.fov_deg) / 2
            for t in times:
                p, hd = th.position_at(float(t))  # as Simulator.threat_states
                e = np.array([p[0], p[1], float(sim.world.terrain_height(p[None])[0]) + th.eye_height_m])
                ci = np.flatnonzero(~seen)
                d = tg[ci] - e[None]
                m = d[:, 0] ** 2 + d[:, 1] ** 2 + d[:, 2] ** 2 <= th.range_m ** 2
                if half < math.pi:
                    b = np.arctan2(d[:, 1], d[:, 0])
                    m &= np.abs((b - hd + math.pi) % (2 * math.pi) - math.pi) <= half
                ci = ci[m]
                if len(ci):
                    los = sim.world.line_of_sight_pairs(np.repeat(e[None], len(ci), axis=0), tg[ci])
                    seen[ci[los]] = True
        out = np.zeros(self.grid.n_cells, dtype=bool)
        out[idx] = seen
        return out.reshape(self.grid.shape)

    def hidden_cells(self, seen: np.ndarray) -> np.ndarray:
        """Free cells with no seen cell among their 8 neighbours."""
        s = np.pad(seen, 1)
        grown = np.zeros_like(seen)
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                grown |= s[1 + dx:1 + dx + seen.shape[0], 1 + dy:1 + dy + seen.shape[1]]
        return self.free & ~grown

    def path(self, ok: np.ndarray, a_xy, b_xy) -> np.ndarray | None:
        """Shortest 8-connected path of cells in ``ok`` from the cell of ``a_xy`` to that of
        ``b_xy`` (steps whose middle keeps the clearance), as world points ``a → ... → b``,
        shortened along straight lines inside ``ok``; None when there is none."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import dijkstra

        g = self.grid
        ia, ib = g.world_to_cell(np.asarray(a_xy)), g.world_to_cell(np.asarray(b_xy))
        if not (g.in_bounds(ia) and g.in_bounds(ib) and ok[tuple(ia)] and ok[tuple(ib)]):
            return None
        nx, ny = g.shape
        ids = np.arange(nx * ny).reshape(nx, ny)
        rows, cols, w = [], [], []
        for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
            xa = slice(0, nx - dx)
            xb = slice(dx, nx)
            ya = slice(max(0, -dy), ny - max(0, dy))
            yb = slice(max(0, dy), ny + min(0, dy))
            m = ok[xa, ya] & ok[xb, yb]
            m &= self._mid_clear(dx, dy) >= _EDGE_CLEARANCE_M
            if dx and dy:  # no corner cutting
                m &= ok[xb, ya] & ok[xa, yb]
            rows.append(ids[xa, ya][m])
            cols.append(ids[xb, yb][m])
            w.append(np.full(int(m.sum()), math.hypot(dx, dy)))
        r, c, ww = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
        G = coo_matrix((ww, (r, c)), shape=(nx * ny, nx * ny)).tocsr()
        sa, sb = int(ids[tuple(ia)]), int(ids[tuple(ib)])
        dist, pred = dijkstra(G, directed=False, indices=sa, return_predecessors=True)
        if not np.isfinite(dist[sb]):
            return None
        chain = [sb]
        while chain[-1] != sa:
            chain.append(int(pred[chain[-1]]))
        cells = np.array([divmod(k, ny) for k in reversed(chain)])
        pts = np.vstack([np.asarray(a_xy, float), g.cell_to_world(cells)[1:-1], np.asarray(b_xy, float)])
        return self._shorten(pts, ok)

    def _mid_clear(self, dx: int, dy: int) -> np.ndarray:
        """Clearance at the middles of the steps ``(i, j) -> (i + dx, j + dy)`` for every valid
        start cell, shaped like the valid ``(i, j)`` block."""
        nx, ny = self.grid.shape
        i = np.arange(0, nx - dx)
        j = np.arange(max(0, -dy), ny - max(0, dy))
        # the centre of cell i is half-cell index 2i, the middle of the step 2i + dx
        return self.half_clear[np.ix_(2 * i + dx, 2 * j + dy)]

    def _segment_ok(self, a, b, ok) -> bool:
        n = max(int(math.ceil(math.dist(a, b) / 0.25)), 1)
        q = a[None] + (b - a)[None] * np.linspace(0.0, 1.0, n + 1)[:, None]
        ij = self.grid.world_to_cell(q)
        if not self.grid.in_bounds(ij).all() or not ok[ij[:, 0], ij[:, 1]].all():
            return False
        return not self.sim.scenario.objects or bool(self.sim.world.clearance(q).min() >= _SHORTCUT_CLEARANCE_M)

    def _shorten(self, pts: np.ndarray, ok: np.ndarray) -> np.ndarray:
        out = [pts[0]]
        i = 0
        while i < len(pts) - 1:
            j = i + 1
            while j + 1 < len(pts) and self._segment_ok(pts[i], pts[j + 1], ok):
                j += 1
            out.append(pts[j])
            i = j
        return np.asarray(out)


def _scenario(lay: _Layout, family: str, seed: int, cfg: FamilyConfig, threats, route=()) -> Scenario:
    yaw = math.atan2(lay.goal[1] - lay.start[1], lay.goal[0] - lay.start[0])
    return Scenario(name=world_name(family, seed), seed=int(seed), time_limit_s=float(cfg.time_limit_s),
                    bounds_m=lay.bounds, terrain=lay.terrain, objects=tuple(lay.objects), threats=tuple(threats),
                    start=Pose2(lay.start[0], lay.start[1], _rnd(yaw, 4)), goal_xy=lay.goal,
                    covert_route=tuple(route), source=f"generate_family({family!r}, {seed})",
                    description=lay.description)


def _round_pts(pts) -> tuple:
    return tuple((_rnd(float(x), 2), _rnd(float(y), 2)) for x, y in pts)


def _finish(lay: _Layout, family: str, seed: int, cfg: FamilyConfig, rng, draw: int, tally: dict) -> FamilyWorld | None:
    """Threats, the hidden route and every check for one layout; None to draw again (``tally``
    counts the reasons)."""

    def no(reason: str) -> None:
        tally[reason] = tally.get(reason, 0) + 1
    proto = _scenario(lay, family, seed, cfg, (ThreatSpec(waypoints=(lay.goal,)),))
    world = World(proto)
    base = _Search(Simulator(proto, world=world))
    for xy in (lay.start, lay.goal):
        if lay.objects and world.clearance(np.asarray([xy]))[0] < _FREE_M:
            return no("start or goal not free")
    for _ in range(lay.threat_draws):
        threats = lay.threats(rng)
        if not threats:
            no("no threats drawn")
            continue
        if lay.objects and any(th.eye_height_m <= _GROUND_EYE_M
                               and world.clearance(np.asarray(th.waypoints)).min() < 1.0 for th in threats):
            no("a ground threat inside an object")
            continue
        scn = _scenario(lay, family, seed, cfg, threats)
        sim = Simulator(scn, world=world)
        search = base.with_threats(sim)
        seen = search.seen_cells()
        hidden = search.hidden_cells(seen)
        legs, windows, period = None, (), 0.0
        if lay.timed is None:
            pts = search.path(hidden, lay.start, lay.goal)
            if pts is None:
                no("no hidden route")
                continue
            route = _round_pts(pts[1:-1])
        else:
            if search.path(hidden, lay.start, lay.goal) is not None:
                return no("a route hidden at all times (no timing needed)")
            wait, hide = lay.timed[0], lay.timed[-1]
            a = search.path(search.free, lay.start, wait)
            b = search.path(search.free, hide, lay.goal)
            if a is None or b is None:
                no("no route to or from the sheds")
                continue
            route = _round_pts(list(a[1:]) + list(lay.timed[1:]) + list(b[1:-1]))
            iw = len(a) - 1
            legs = ((0, iw), (iw, len(route) + 1))
        scn = dataclasses.replace(scn, covert_route=route)
        poly = _polyline(scn, route)
        if _length(poly) / REF_SPEED_MPS > _MAX_ROUTE_TIME_SHARE * cfg.time_limit_s:
            no("hidden route too long for the time limit")
            continue
        chk = check_route(scn, sim)
        if not chk.collision_free:
            no("route check: too close to an object")
            continue
        if _max_slope_deg(sim, poly) > MAX_ROUTE_SLOPE_DEG:
            no("route check: too steep")
            continue
        if legs is None:
            if not chk.hidden:
                no("route check: seen")
                continue
        else:
            # the robot waits at the start and at the wait point: hidden there at all times, any heading
            waits = np.array([[*poly[i], h] for i, _ in legs
                              for h in np.linspace(-math.pi, math.pi, 8, endpoint=False)])
            if _seen_static_and_moving(scn, sim, waits, _check_times(scn)).any():
                no("a wait point is seen")
                continue
            period = max(_period(t) for t in scn.threats)
            dep = np.arange(0.0, period, 0.5)
            windows = tuple(_windows(dep, timed_leg_exposure(scn, poly[i:j + 1], dep, sim), period) for i, j in legs)
            if not all(w and max(b - a for a, b in w) >= cfg.min_window_s for w in windows):
                no("no departure window")
                continue
            best = [max(w, key=lambda x: x[1] - x[0]) for w in windows]
            scn = dataclasses.replace(scn, description=scn.description + (
                f" Hidden route at {REF_SPEED_MPS:g} m/s, with the patrol's period {period:.1f} s: leave the start "
                f"at a time t with t mod {period:.1f} in [{best[0][0]:.1f}, {best[0][1]:.1f}] s, wait at "
                f"({poly[legs[1][0]][0]:.1f}, {poly[legs[1][0]][1]:.1f}), leave it at t mod {period:.1f} in "
                f"[{best[1][0]:.1f}, {best[1][1]:.1f}] s."))
        short = search.path(search.free, lay.start, lay.goal)
        if short is None:
            return no("no collision-free route")
        exposure = float(np.mean(_exposure_at_speed(scn, sim, short)))
        if exposure < cfg.min_shortest_exposure:
            no("too easy (the shortest route is hidden)")
            continue
        if _length(poly) < cfg.min_detour * _length(short):
            no("too easy (the hidden route is about as short as the shortest)")
            continue
        return FamilyWorld(scn, family, seed, draw, exposure, legs, windows, period, tuple(sorted(tally.items())))
    return None


def _max_slope_deg(sim, poly) -> float:
    """Steepest terrain slope (degrees) along ``poly`` (every 0.5 m, central differences of 0.25 m)."""
    p = _resample(poly, 0.5)
    h = 0.25
    z = sim.world.terrain_height
    gx = (z(p + [h, 0.0]) - z(p - [h, 0.0])) / (2 * h)
    gy = (z(p + [0.0, h]) - z(p - [0.0, h])) / (2 * h)
    return float(np.degrees(np.arctan(np.hypot(gx, gy))).max())


def _exposure_at_speed(scn, sim, poly) -> np.ndarray:
    """Per 0.5 m sample of ``poly``: seen by a robot driving it at 1 m/s from t = 0."""
    poses = _poses(poly, 0.5 * REF_SPEED_MPS)
    if all(t.is_static for t in scn.threats):
        return sim.sight_truth_many(poses, 0.0).any(axis=1)
    s = sim.sight_truth_many(poses, 0.5 * np.arange(len(poses))).any(axis=2)
    return s[np.arange(len(poses)), np.arange(len(poses))]


def _windows(dep: np.ndarray, seen: np.ndarray, period: float) -> tuple[tuple[float, float], ...]:
    """Runs of hidden departures ``(t0, t1)`` (wrapping around the period)."""
    ok = ~seen
    if ok.all():
        return ((0.0, period),)
    k0 = int(np.argmax(~ok))  # start the scan at a seen departure: runs do not wrap
    order = np.r_[k0:len(ok), 0:k0]
    out, run = [], []
    for k in order:
        if ok[k]:
            run.append(k)
        elif run:
            out.append(run)
            run = []
    if run:
        out.append(run)
    return tuple((float(dep[r[0]]), float(dep[r[0]] + 0.5 * (len(r) - 1))) for r in out)


# ----------------------------------------------------------------------------- layout utilities
def _rnd(x, n: int | None = None):
    """``round`` of ``x`` as a Python float (never a numpy scalar: the scenario's repr stays plain)."""
    return round(float(x)) if n is None else round(float(x), n)


def _u(rng, r) -> float:
    return float(rng.uniform(r[0], r[1]))


def _i(rng, r) -> int:
    return int(rng.integers(r[0], r[1] + 1))


def _n(per_ha: float, size_m: float) -> int:
    return int(_rnd(per_ha * (size_m / 100.0) ** 2))


def _det(rng, cfg) -> float:
    return _rnd(_u(rng, cfg.detection_time_s), 2)


def _static(rng, cfg, xy, range_m, fov_deg, heading_deg=0.0, eye_m=1.7) -> ThreatSpec:
    return ThreatSpec(waypoints=((_rnd(xy[0], 2), _rnd(xy[1], 2)),), eye_height_m=_rnd(eye_m, 2),
                      range_m=_rnd(range_m, 1), fov_deg=_rnd(min(fov_deg, 360.0), 1),
                      heading_deg=_rnd(heading_deg, 1), detection_time_s=_det(rng, cfg))


def _patrol(rng, cfg, wps, speed, range_m, fov_deg) -> ThreatSpec:
    return ThreatSpec(waypoints=tuple((_rnd(x, 2), _rnd(y, 2)) for x, y in wps), speed_mps=_rnd(speed, 2),
                      range_m=_rnd(range_m, 1), fov_deg=_rnd(min(fov_deg, 360.0), 1), detection_time_s=_det(rng, cfg))


def _box(kind, c, lx, ly, h, yaw=0.0) -> ObjectSpec:
    return ObjectSpec(kind, (_rnd(c[0], 2), _rnd(c[1], 2)), size=(_rnd(lx, 2), _rnd(ly, 2), _rnd(h, 2)),
                      yaw_deg=_rnd(yaw, 1))


def _near_polyline(poly: np.ndarray, c, r: float) -> bool:
    """Whether point ``c`` lies within ``r`` of polyline ``poly``."""
    p = np.asarray(c, float)
    a, b = poly[:-1], poly[1:]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
    return bool((np.hypot(*(a + t[:, None] * ab - p).T) < r).any())


def _offset_polyline(poly: np.ndarray, off: float, ext_m: float = 0.0) -> np.ndarray:
    """``poly`` offset by ``off`` m to its left (negative: right), mitred at the vertices, the
    ends extended by ``ext_m`` along the first and last segments."""
    d = np.diff(poly, axis=0)
    u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    nrm = np.column_stack([-u[:, 1], u[:, 0]])
    out = [poly[0] - ext_m * u[0] + off * nrm[0]]
    for k in range(1, len(poly) - 1):
        m = nrm[k - 1] + nrm[k]
        m /= np.hypot(*m)
        out.append(poly[k] + m * off / float(m @ nrm[k]))
    out.append(poly[-1] + ext_m * u[-1] + off * nrm[-1])
    return np.asarray(out)


def _clutter(rng, objs, size_m, spec, keep_out=None) -> None:
    """Scatter the kinds of ``spec`` (``[(maker, per_ha, min_gap_m)]``) with the shared placer."""
    bounds = (0.0, 0.0, size_m, size_m)
    for make, per_ha, gap in spec:
        _place(rng, objs, make, _n(per_ha, size_m), bounds, gap, keep_out=keep_out)


def _keep_clear(points, r):
    """A ``keep_out`` for :func:`encomp.sim.generate.place`: no footprint within ``r`` of ``points``."""
    pts = np.asarray(points, float).reshape(-1, 2)

    def reject(c, o) -> bool:
        return bool((np.hypot(*(pts - np.asarray(c)).T) < r + o.footprint_radius_m).any())
    return reject


# ----------------------------------------------------------------------------- street-grid-patrol
def _street_grid(rng, cfg: StreetGridConfig) -> _Layout | None:
    S = float(cfg.size_m)
    W = _u(rng, cfg.street_m)
    n = _i(rng, cfg.blocks)
    x0 = W / 2 + 1.0
    P = (S - 2 * x0) / n
    if P - W < 8.0:
        return None
    L = x0 + P * np.arange(n + 1)  # street centre lines (x and y alike)
    # the hidden route along streets: a monotone staircase (0, 0) -> (n, n) of R and U moves
    for _ in range(50):
        moves = rng.permutation(["R"] * n + ["U"] * n)
        nodes = [(0, 0)]
        for m in moves:
            i, j = nodes[-1]
            nodes.append((i + 1, j) if m == "R" else (i, j + 1))
        # a line is only crossed by the route where it enters and leaves it by the same kind of move
        cross_v = [(nodes[k][0], nodes[k][1]) for k in range(1, 2 * n) if moves[k - 1] == moves[k] == "R"]
        cross_h = [(nodes[k][0], nodes[k][1]) for k in range(1, 2 * n) if moves[k - 1] == moves[k] == "U"]
        if len(cross_v) + len(cross_h) >= cfg.n_watchers + 1 and cross_h:
            break
    else:
        return None
    objs: list = []
    for i in range(n):
        for j in range(n):
            c = ((L[i] + L[i + 1]) / 2, (L[j] + L[j + 1]) / 2)
            objs.append(_box("building", c, P - W, P - W, _u(rng, cfg.building_height_m)))
    patrol_at = cross_h[int(rng.integers(len(cross_h)))]
    rest_h = [c for c in cross_h if c != patrol_at]
    order = list(rng.permutation(len(cross_v))) + [len(cross_v) + k for k in rng.permutation(len(rest_h))]
    cands = cross_v + rest_h
    watched = [cands[k] for k in order[:cfg.n_watchers]]
    barricades = []

    def barricade(c, axis_vertical: bool, side: int) -> None:
        # a wall across the street at c's intersection, on the side `side` (-1 / +1)
        off = side * (W / 2 + 1.0)
        h = _u(rng, cfg.barricade_height_m)
        if axis_vertical:  # across an avenue (x = L[i]), south (-1) or north (+1) of the crossing
            barricades.append(_box("wall", (L[c[0]], L[c[1]] + off), W + 1.0, 0.4, h))
        else:  # across a cross street (y = L[j]), west (-1) or east (+1)
            barricades.append(_box("wall", (L[c[0]] + off, L[c[1]]), 0.4, W + 1.0, h))

    watchers_spec = []
    for c in watched:
        vertical = c in cross_v
        k_line, k_cross = (c[0], c[1]) if vertical else (c[1], c[0])
        ends = [e for e in (0, n) if e != k_cross]
        end = ends[int(rng.integers(len(ends)))]
        side = -1 if end < k_cross else 1
        barricade(c, vertical, side)
        pos = (L[k_line], L[end]) if vertical else (L[end], L[k_line])
        heading = (90.0 if side < 0 else -90.0) if vertical else (0.0 if side < 0 else 180.0)
        watchers_spec.append((pos, heading))
    # the patrol: a stretch of the cross street the route crosses at patrol_at, one side of it
    ci, pj = patrol_at
    sides = [s for s in (-1, 1) if 0 <= ci + s <= n]
    side = sides[int(rng.integers(len(sides)))]
    k = _i(rng, cfg.patrol_blocks)
    far = min(max(ci + side * k, 0), n)
    barricade(patrol_at, False, side)
    near_x = L[ci] + side * (W / 2 + 3.0)
    patrol_wps = ((L[far], L[pj]), (near_x, L[pj]))
    objs += barricades
    # parked cars at the curbs, clear of intersections and barricades
    for a in range(n + 1):
        for b in range(n):
            for vertical in (True, False):
                if rng.random() >= cfg.car_prob:
                    continue
                along = float(rng.uniform(L[b] + W / 2 + 3.0, L[b + 1] - W / 2 - 3.0))
                off = float(rng.choice([-1.0, 1.0])) * (W / 2 - 1.2)
                c = (L[a] + off, along) if vertical else (along, L[a] + off)
                if any(math.dist(c, o.center) < 6.0 for o in barricades):
                    continue
                objs.append(_box("box", c, 1.8 if vertical else 4.4, 4.4 if vertical else 1.8, 1.5))

    def threats(rng) -> tuple:
        out = [_static(rng, cfg, pos, _u(rng, cfg.watcher_range_m), _u(rng, cfg.watcher_fov_deg), hd)
               for pos, hd in watchers_spec]
        out.append(_patrol(rng, cfg, patrol_wps, _u(rng, cfg.patrol_speed_mps), _u(rng, cfg.patrol_range_m),
                           _u(rng, cfg.patrol_fov_deg)))
        return tuple(out)

    desc = (f"street-grid-patrol: {n} x {n} blocks, streets {W:.1f} m; start and goal on opposite corners; "
            f"{len(watchers_spec)} watchers down streets the hidden route crosses behind barricades; "
            f"a patrol on a cross street.")
    return _Layout((0.0, 0.0, S, S), Terrain("flat"), objs, (float(L[0]), float(L[0])), (float(L[n]), float(L[n])),
                   desc, threats, threat_draws=3)


# ----------------------------------------------------------------------------- multi-side
def _multi_side(rng, cfg: MultiSideConfig) -> _Layout | None:
    S = float(cfg.size_m)
    start = (_rnd(_u(rng, (6.0, 12.0)), 2), _rnd(_u(rng, (0.35 * S, 0.65 * S)), 2))
    goal = (_rnd(S - _u(rng, (6.0, 12.0)), 2), _rnd(_u(rng, (0.35 * S, 0.65 * S)), 2))
    nb = _i(rng, cfg.n_bends)
    xs = np.linspace(start[0], goal[0], nb + 2)
    ys = np.interp(xs, [start[0], goal[0]], [start[1], goal[1]])
    # the corridor bows to one side of the straight line (the straight line is open ground)
    t = (xs - xs[0]) / (xs[-1] - xs[0])
    bow_sign, bow = float(rng.choice([-1.0, 1.0])), _u(rng, cfg.bow_m)
    ys[1:-1] += bow_sign * bow * np.sin(math.pi * t[1:-1]) + rng.uniform(-cfg.jitter_m, cfg.jitter_m, nb)
    ys = np.clip(ys, 0.12 * S, 0.88 * S)
    poly = np.column_stack([xs, ys])
    # the flank the corridor bows to: its observer beyond the corridor's far lining, inside the world
    mid = (np.asarray(start) + np.asarray(goal)) / 2
    room = (S - 3.0 - mid[1]) if bow_sign > 0 else (mid[1] - 3.0)
    bow_side_d = min(bow + cfg.cover_offset_m[1] + 9.0 + _u(rng, (6.0, 15.0)), room)
    objs: list = []
    # line both sides of the corridor with pieces of cover along its offset lines (mitred at the
    # bends, a post on each corner); a door between two pieces has a screen wall outside it, a
    # passage between them
    for side in (-1.0, 1.0):
        off = _u(rng, cfg.cover_offset_m)
        line = _offset_polyline(poly, side * off, ext_m=3.0)
        for k, (a, b) in enumerate(zip(line[:-1], line[1:])):
            seg = float(np.hypot(*(b - a)))
            u = (b - a) / seg
            out = side * np.array([-u[1], u[0]])
            yaw = math.degrees(math.atan2(u[1], u[0]))
            s = 0.0
            while s < seg - 0.5:
                ln = min(_u(rng, (6.0, 14.0)), seg - s)
                kind = str(rng.choice(["wall", "box", "building"], p=[0.5, 0.3, 0.2]))
                depth, h = {"wall": (0.4, _u(rng, (2.0, 3.0))), "box": (_u(rng, (2.5, 4.0)), _u(rng, (2.5, 3.5))),
                            "building": (_u(rng, (5.0, 9.0)), _u(rng, (4.0, 10.0)))}[kind]
                objs.append(_box(kind, a + u * (s + ln / 2) + out * (depth / 2), ln, depth, h, yaw))
                s += ln
                if s < seg - 0.5 and rng.random() < cfg.door_prob:
                    g = _u(rng, cfg.door_m)
                    objs.append(_box("wall", a + u * (s + g / 2) + out * (depth + cfg.screen_gap_m + 0.2),
                                     g + 6.0, 0.4, _u(rng, (2.0, 3.0)), yaw))
                    s += g
            if k > 0:
                objs.append(_box("box", a + out * 0.6, 1.2, 1.2, 3.0, yaw))
    _clutter(rng, objs, S, [(_building, cfg.buildings_per_ha, 4.0), (_wall, cfg.walls_per_ha, 2.0),
                            (_tree, cfg.trees_per_ha, 1.5), (_bush, cfg.bushes_per_ha, 1.5),
                            (_rock, cfg.rocks_per_ha, 1.0)],
             keep_out=lambda c, o: _near_polyline(poly, c, 5.0 + o.footprint_radius_m)
             or min(math.dist(c, start), math.dist(c, goal)) < 4.0 + o.footprint_radius_m)

    e = (np.asarray(goal) - np.asarray(start)) / math.dist(start, goal)
    nrm = np.array([-e[1], e[0]])

    def threats(rng) -> tuple:
        # both flanks of the straight line (the one the corridor bows to beyond the corridor),
        # then ahead of the goal and behind the start, off the corridor's axis
        extra = list(rng.permutation(["ahead", "behind"]))
        chosen = ["left", "right"] + extra[:max(_i(rng, cfg.n_observers) - 2, 0)]
        out = []
        for sd in chosen:
            if sd in ("left", "right"):
                side = 1.0 if sd == "left" else -1.0
                d = bow_side_d if side == bow_sign else _u(rng, (20.0, 40.0))
                p = np.asarray(start) + e * _u(rng, (0.25, 0.75)) * math.dist(start, goal) + nrm * side * d
                aim = p - nrm * side * d
            else:
                end = np.asarray(goal) if sd == "ahead" else np.asarray(start)
                lateral = float(rng.choice([-1.0, 1.0])) * _u(rng, (15.0, 35.0))
                p = end + e * (4.0 if sd == "ahead" else -4.0) + nrm * lateral
                aim = (np.asarray(start) + np.asarray(goal)) / 2
            p = np.clip(p, 3.0, S - 3.0)
            hd = math.degrees(math.atan2(aim[1] - p[1], aim[0] - p[0])) + _u(rng, (-15.0, 15.0))
            out.append(_static(rng, cfg, (float(p[0]), float(p[1])), _u(rng, cfg.observer_range_m),
                               _u(rng, cfg.observer_fov_deg), hd))
        return tuple(out)

    desc = (f"multi-side: a corridor of cover with {nb} bends from west to east; observers on "
            f"several sides.")
    return _Layout((0.0, 0.0, S, S), Terrain("flat"), objs, start, goal, desc, threats, threat_draws=6)


# ----------------------------------------------------------------------------- elevated
def _elevated(rng, cfg: ElevatedConfig) -> _Layout | None:
    S = float(cfg.size_m)
    start = (_rnd(_u(rng, (6.0, 12.0)), 2), _rnd(_u(rng, (0.2 * S, 0.8 * S)), 2))
    goal = (_rnd(S - _u(rng, (6.0, 12.0)), 2), _rnd(_u(rng, (0.2 * S, 0.8 * S)), 2))
    nt = _i(rng, cfg.n_towers)
    objs: list = []
    posts = []
    for k in range(nt):
        for _ in range(30):
            lo, hi = (0.3 * S, 0.7 * S) if nt == 1 else ((0.22 * S, 0.48 * S) if k == 0 else (0.52 * S, 0.78 * S))
            p = (_u(rng, (lo, hi)), _u(rng, (0.25 * S, 0.75 * S)))
            if min(math.dist(p, start), math.dist(p, goal)) > 30.0:
                break
        else:
            return None
        eye = _u(rng, cfg.eye_height_m)
        roof = rng.random() < cfg.rooftop_prob
        if roof:  # the observer at a corner of a roof, eye 1.7 m above it
            lx, ly = _u(rng, (8.0, 14.0)), _u(rng, (8.0, 14.0))
            corner = np.array([float(rng.choice([-1.0, 1.0])), float(rng.choice([-1.0, 1.0]))])
            c = np.asarray(p) - corner * np.array([lx / 2 - 1.0, ly / 2 - 1.0])
            objs.append(_box("building", c, lx, ly, eye - 1.7))
            hd = math.degrees(math.atan2(corner[1], corner[0]))
            posts.append((p, eye, hd, True))
        else:  # a slim tower
            objs.append(_box("box", p, 2.0, 2.0, eye - 1.7))
            posts.append((p, eye, 0.0, False))
        m = _i(rng, cfg.ring_buildings)
        a0 = float(rng.uniform(0, 2 * math.pi))
        for q in range(m):
            ang = a0 + 2 * math.pi * q / m + float(rng.uniform(-0.2, 0.2))
            r = _u(rng, cfg.ring_radius_m)
            c = (p[0] + r * math.cos(ang), p[1] + r * math.sin(ang))
            if not (6.0 <= c[0] <= S - 6.0 and 6.0 <= c[1] <= S - 6.0):
                continue
            if min(math.dist(c, start), math.dist(c, goal)) < 12.0:
                continue
            objs.append(_box("building", c, _u(rng, (6.0, 12.0)), _u(rng, (6.0, 12.0)),
                             _u(rng, cfg.building_height_m), math.degrees(ang)))
    _clutter(rng, objs, S, [(_wall, cfg.walls_per_ha, 2.0), (_tree, cfg.trees_per_ha, 1.5),
                            (_bush, cfg.bushes_per_ha, 1.5)],
             keep_out=_keep_clear([start, goal] + [p for p, *_ in posts], 4.0))

    def threats(rng) -> tuple:
        out = []
        for p, eye, hd, roof in posts:
            fov = _u(rng, cfg.rooftop_fov_deg) if roof else 360.0
            out.append(_static(rng, cfg, p, _u(rng, cfg.tower_range_m), fov, hd, eye_m=eye))
        for _ in range(_i(rng, cfg.n_ground_watchers)):
            p = (_u(rng, (0.3 * S, 0.7 * S)), float(rng.choice([_u(rng, (5.0, 15.0)), S - _u(rng, (5.0, 15.0))])))
            hd = math.degrees(math.atan2(S / 2 - p[1], S / 2 - p[0]))
            out.append(_static(rng, cfg, p, _u(rng, cfg.ground_range_m), _u(rng, cfg.ground_fov_deg), hd))
        return tuple(out)

    desc = (f"elevated: {nt} observer(s) {', '.join(f'{e:.1f} m' for _, e, _, _ in posts)} up on towers or roofs, "
            f"ringed by buildings.")
    return _Layout((0.0, 0.0, S, S), Terrain("flat"), objs, start, goal, desc, threats, threat_draws=4)


# ----------------------------------------------------------------------------- terrain
def _terrain(rng, cfg: TerrainConfig) -> _Layout | None:
    S = float(cfg.size_m)
    ys, yg = _u(rng, (0.45 * S, 0.6 * S)), _u(rng, (0.45 * S, 0.6 * S))
    start, goal = (_rnd(_u(rng, (8.0, 12.0)), 2), _rnd(ys, 2)), (_rnd(S - _u(rng, (8.0, 12.0)), 2), _rnd(yg, 2))
    sig = _u(rng, cfg.ridge_sigma_m)
    amp = _u(rng, cfg.ridge_height_m)
    bow = _u(rng, cfg.bow_m)
    off = 1.5 * sig

    def ridge(dy: float, a: float) -> list:
        # a quadratic Bezier from north of the start, bowing south, to north of the goal
        p0 = np.array([start[0] + 2.0, start[1] + off + dy])
        p2 = np.array([goal[0] - 2.0, goal[1] + off + dy])
        p1 = np.array([S / 2, (p0[1] + p2[1]) / 2 - 2 * bow])
        ts = np.linspace(0, 1, 400)
        curve = (1 - ts)[:, None] ** 2 * p0 + 2 * ((1 - ts) * ts)[:, None] * p1 + ts[:, None] ** 2 * p2
        s = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(curve, axis=0).T))])
        q = np.arange(0.0, s[-1] + 1e-9, 0.8 * sig)
        hx, hy = np.interp(q, s, curve[:, 0]), np.interp(q, s, curve[:, 1])
        each = a * 0.8 / math.sqrt(2 * math.pi)  # Gaussians 0.8 sigma apart sum to a crest of height a
        return [(_rnd(float(x), 2), _rnd(float(y), 2), _rnd(sig, 2), _rnd(each, 3)) for x, y in zip(hx, hy)
                if -10 <= y <= S + 10]

    hills = ridge(0.0, amp)
    valley = rng.random() < cfg.valley_prob
    if valley:  # a second, parallel ridge south of the route: the route runs in the valley
        hills += ridge(-(2 * off + _u(rng, (10.0, 16.0))), _u(rng, cfg.ridge_height_m))
    posts = []
    for _ in range(_i(rng, cfg.n_watchers)):
        posts.append(((_u(rng, (0.25 * S, 0.75 * S)), S - _u(rng, (6.0, 20.0))), -90.0))
    if valley:
        posts.append(((_u(rng, (0.3 * S, 0.7 * S)), _u(rng, (4.0, 10.0))), 90.0))
    for p, _ in posts:
        knoll = (_rnd(_u(rng, (8.0, 12.0)), 2), _rnd(_u(rng, cfg.knoll_height_m), 2))  # sigma, height
        hills.append((_rnd(p[0], 2), _rnd(p[1], 2)) + knoll)
    terrain = Terrain("hills", seed=int(rng.integers(1 << 30)), n_hills=int(rng.integers(2, 5)), amplitude_m=1.5,
                      sigma_m=(10.0, 25.0), resolution_m=1.0, hills=tuple(hills))
    objs: list = []
    _clutter(rng, objs, S, [(_rock, cfg.rocks_per_ha, 1.0), (_bush, cfg.bushes_per_ha, 1.0),
                            (_tree, cfg.trees_per_ha, 1.5)], keep_out=_keep_clear([start, goal], 3.0))

    def threats(rng) -> tuple:
        return tuple(_static(rng, cfg, p, _u(rng, cfg.watcher_range_m),
                             360.0 if rng.random() < 0.5 else 200.0, hd) for p, hd in posts)

    desc = (f"terrain: a ridge {amp:.1f} m high bowing {bow:.0f} m away from the watchers"
            + (" and a second ridge south of it (a valley between)" if valley else "") + "; few objects.")
    return _Layout((0.0, 0.0, S, S), terrain, objs, start, goal, desc, threats, threat_draws=3)


# ----------------------------------------------------------------------------- forest-patrol
def _forest_patrol(rng, cfg: ForestPatrolConfig) -> _Layout | None:
    S = float(cfg.size_m)
    start = (_rnd(_u(rng, (6.0, 12.0)), 2), _rnd(_u(rng, (0.2 * S, 0.8 * S)), 2))
    goal = (_rnd(S - _u(rng, (6.0, 12.0)), 2), _rnd(_u(rng, (0.2 * S, 0.8 * S)), 2))
    terrain = Terrain("hills", seed=int(rng.integers(1 << 30)), n_hills=int(rng.integers(6, 13)),
                      amplitude_m=_rnd(_u(rng, cfg.hill_amplitude_m), 2), sigma_m=(8.0, 25.0), resolution_m=1.0)
    objs: list = []
    _clutter(rng, objs, S, [(_tree, _u(rng, cfg.trees_per_ha), 1.0), (_bush, cfg.bushes_per_ha, 1.0),
                            (_rock, cfg.rocks_per_ha, 1.0)], keep_out=_keep_clear([start, goal], 2.5))

    frozen = tuple(objs)
    arrays = footprint_arrays(frozen)

    def threats(rng) -> tuple:
        out = []
        want = _i(rng, cfg.n_patrols)
        for _ in range(10 * want):
            if len(out) == want:
                break
            c = np.array([_u(rng, (0.25 * S, 0.75 * S)), _u(rng, (0.15 * S, 0.85 * S))])
            m = _i(rng, cfg.patrol_waypoints)
            a0 = float(rng.uniform(0, 2 * math.pi))
            wps = []
            for q in range(m):
                for _ in range(20):  # a waypoint clear of the trees
                    ang = a0 + 2 * math.pi * q / m + float(rng.uniform(-0.4, 0.4))
                    r = _u(rng, (10.0, 25.0))
                    w = np.clip(c + r * np.array([math.cos(ang), math.sin(ang)]), 3.0, S - 3.0)
                    if objects_clearance(frozen, w[None], arrays)[0][0] >= 1.2:
                        break
                wps.append((float(w[0]), float(w[1])))
            if min(min(math.dist(w, start), math.dist(w, goal)) for w in wps) < 20.0:
                continue
            out.append(_patrol(rng, cfg, wps, _u(rng, cfg.patrol_speed_mps), _u(rng, cfg.patrol_range_m),
                               _u(rng, cfg.patrol_fov_deg)))
        if len(out) < want:
            return ()
        for _ in range(_i(rng, cfg.n_static)):
            p = (_u(rng, (0.3 * S, 0.7 * S)), _u(rng, (0.1 * S, 0.9 * S)))
            out.append(_static(rng, cfg, p, _u(rng, cfg.patrol_range_m), 360.0))
        return tuple(out)

    desc = "forest-patrol: dense forest on hills, patrols walking loops."
    return _Layout((0.0, 0.0, S, S), terrain, objs, start, goal, desc, threats, threat_draws=6)


# ----------------------------------------------------------------------------- open-timing
def _open_timing(rng, cfg: OpenTimingConfig) -> _Layout | None:
    S = float(cfg.size_m)
    start = (_rnd(_u(rng, (6.0, 10.0)), 2), _rnd(_u(rng, (0.35 * S, 0.65 * S)), 2))
    goal = (_rnd(S - _u(rng, (6.0, 10.0)), 2), _rnd(_u(rng, (0.35 * S, 0.65 * S)), 2))
    xp = _u(rng, (0.45 * S, 0.55 * S))
    yc = _u(rng, (0.35 * S, 0.65 * S))
    sheds = []
    for side in (-1, 1):
        ln, dp, h = _u(rng, cfg.shed_length_m), _u(rng, cfg.shed_depth_m), _u(rng, cfg.shed_height_m)
        cx = xp + side * (_u(rng, cfg.shed_gap_m) + dp / 2)
        cy = yc + _u(rng, (-3.0, 3.0))
        sheds.append(_box("building", (cx, cy), dp, ln, h))
    (w, e) = sheds
    wx0 = w.center[0] - w.size[0] / 2
    ex1 = e.center[0] + e.size[0] / 2
    north = rng.random() < 0.5
    sgn = 1.0 if north else -1.0
    wy = w.center[1] + sgn * (w.size[1] / 2 + 1.5)
    ey = e.center[1] + sgn * (e.size[1] / 2 + 1.5)
    timed = [(wx0 - 1.5, w.center[1]), (wx0 - 1.5, wy), (ex1 + 1.5, ey), (ex1 + 1.5, e.center[1])]
    timed = [(_rnd(x, 2), _rnd(y, 2)) for x, y in timed]
    objs: list = list(sheds)
    _clutter(rng, objs, S, [(_rock, cfg.rocks_per_ha, 1.0), (_bush, cfg.bushes_per_ha, 1.0),
                            (_tree, cfg.trees_per_ha, 1.5)],
             keep_out=lambda c, o: abs(c[0] - xp) < 12.0 + o.footprint_radius_m
             or min(math.dist(c, start), math.dist(c, goal)) < 3.0 + o.footprint_radius_m)

    def threats(rng) -> tuple:
        return (_patrol(rng, cfg, [(xp, 5.0), (xp, S - 5.0)], _u(rng, cfg.patrol_speed_mps),
                        _u(rng, cfg.patrol_range_m), _u(rng, cfg.patrol_fov_deg)),)

    desc = "open-timing: open ground crossed by a patrol's line; two sheds beside it to wait behind."
    return _Layout((0.0, 0.0, S, S), Terrain("flat"), objs, start, goal, desc, threats, threat_draws=3, timed=timed)


# ----------------------------------------------------------------------------- goal-near-observer
def _goal_near_observer(rng, cfg: GoalNearObserverConfig) -> _Layout | None:
    S = float(cfg.size_m)
    start = (_rnd(_u(rng, (6.0, 12.0)), 2), _rnd(_u(rng, (0.2 * S, 0.8 * S)), 2))
    goal = (_rnd(_u(rng, (0.6 * S, 0.85 * S)), 2), _rnd(_u(rng, (0.25 * S, 0.75 * S)), 2))
    r = _u(rng, cfg.goal_distance_m)
    a = float(rng.uniform(-math.pi, math.pi))
    u = np.array([math.cos(a), math.sin(a)])
    obs = np.asarray(goal) + r * u
    if not (4.0 <= obs[0] <= S - 4.0 and 4.0 <= obs[1] <= S - 4.0):
        return None
    objs: list = []
    walled = rng.random() < cfg.wall_prob
    if walled:  # a wall between the goal and the observer, which faces the goal
        c = np.asarray(goal) + 0.5 * r * u
        objs.append(_box("wall", c, 0.4, _u(rng, (6.0, 9.0)), _u(rng, cfg.wall_height_m), math.degrees(a)))
        heading = math.degrees(a + math.pi) + _u(rng, (-30.0, 30.0))
    else:  # the goal behind the observer's back
        heading = math.degrees(a) + _u(rng, (-20.0, 20.0))
    _clutter(rng, objs, S, [(_building, cfg.buildings_per_ha, 4.0), (_wall, cfg.walls_per_ha, 2.0),
                            (_tree, cfg.trees_per_ha, 1.5), (_bush, cfg.bushes_per_ha, 1.5),
                            (_rock, cfg.rocks_per_ha, 1.0)],
             keep_out=_keep_clear([start, goal, tuple(obs), tuple(np.asarray(goal) + 0.5 * r * u)], 4.0))
    obs_xy = (float(obs[0]), float(obs[1]))

    def threats(rng) -> tuple:
        out = [_static(rng, cfg, obs_xy, _u(rng, cfg.observer_range_m), _u(rng, cfg.observer_fov_deg), heading)]
        for _ in range(_i(rng, cfg.n_other_watchers)):
            for _ in range(20):
                p = (_u(rng, (0.25 * S, 0.9 * S)), _u(rng, (5.0, S - 5.0)))
                if math.dist(p, goal) > 30.0 and math.dist(p, start) > 30.0:
                    break
            hd = math.degrees(math.atan2(S / 2 - p[1], S / 2 - p[0]))
            out.append(_static(rng, cfg, p, _u(rng, cfg.watcher_range_m), _u(rng, cfg.watcher_fov_deg), hd))
        return tuple(out)

    desc = (f"goal-near-observer: the goal {r:.1f} m from an observer, hidden "
            + ("behind a wall" if walled else "behind its back") + "; more watchers.")
    return _Layout((0.0, 0.0, S, S), Terrain("flat"), objs, start, goal, desc, threats, threat_draws=4)


_BUILDERS = {"street-grid-patrol": _street_grid, "multi-side": _multi_side, "elevated": _elevated,
             "terrain": _terrain, "forest-patrol": _forest_patrol, "open-timing": _open_timing,
             "goal-near-observer": _goal_near_observer}
