"""Scenario files: schema, loading and validation (simulator layer).

A scenario is a TOML file (read with the standard library's ``tomllib``)::

    name = "urban"                 # optional, default: file stem
    description = "..."            # optional free text
    seed = 7                       # int, seeds every random draw of a run
    time_limit_s = 150.0

    [world]
    bounds_m = [0.0, 0.0, 120.0, 120.0]    # x_min, y_min, x_max, y_max
    [world.terrain]
    kind = "flat"                  # "flat" or "hills"
    # hills only: height = sum of `n_hills` Gaussian bumps drawn from `seed`
    seed = 3
    n_hills = 12
    amplitude_m = 3.0              # max bump height
    sigma_m = [8.0, 20.0]          # bump widths drawn uniformly in this range
    resolution_m = 1.0             # terrain mesh spacing
    hills = [[x, y, sigma_m, amplitude_m], ...]   # optional explicit hills (also for "flat": none)

    [robot]
    start = [10.0, 10.0, 0.0]      # x_m, y_m, yaw_rad
    goal = [100.0, 100.0]          # x_m, y_m
    goal_tolerance_m = 1.5

    [[objects]]                    # any number
    kind = "building"              # building | box | wall | tree | bush | rock
    center = [40.0, 30.0]          # x_m, y_m (base sits on the terrain)
    size = [20.0, 12.0, 8.0]       # building/box/wall: length_x, width_y, height (m)
    yaw_deg = 0.0                  # building/box/wall only
    # tree:  trunk_radius_m, trunk_height_m, canopy_radius_m, canopy_base_m (canopy is a
    #        sphere-ish blob from canopy_base_m to trunk_height_m + canopy_radius_m)
    # bush:  radius_m, height_m   (an ellipsoid)
    # rock:  radius_m, height_m   (a squat ellipsoid)

    [[threats]]                    # at least one
    position = [60.0, 90.0]        # static threat, or:
    # waypoints = [[x, y], ...]; speed_mps = 1.0   (patrol, loops through the waypoints)
    eye_height_m = 1.7             # above the terrain
    range_m = 60.0
    fov_deg = 360.0                # horizontal field of view, centred on heading_deg
    heading_deg = 0.0              # static threats; patrolling threats face their motion
    detection_time_s = 2.0         # time in sight (leaky, see encomp.sim.simulator) to detect

    [reference]                    # optional
    covert_route = [[x, y], ...]   # a hand-drawn hidden route start -> goal (tests measure it)

Every violation raises :class:`~encomp.errors.ScenarioError` naming the file,
the field (``objects[3].size``) and the bad value.

:func:`scenario_to_toml` / :func:`save_scenario` write a :class:`Scenario` back in this
schema, every field explicit and every float as ``repr`` (so it parses back bit for bit):
``parse_scenario_text(scenario_to_toml(s), s.source) == s``. The bundled scenarios
(``urban``, ``forest``, ``mixed``) are package data, ``encomp._scenarios``, read with
:mod:`importlib.resources` (the repository's ``scenarios/`` folder).
"""
from __future__ import annotations

import dataclasses
import importlib.resources
import math
import tomllib  # standard library from Python 3.11 (pyproject: requires-python >= 3.11)
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from encomp._io import write_atomic
from encomp.sim.footprints import point_in_objects
from encomp.errors import ScenarioError
from encomp.geometry import Pose2

__all__ = [
    "Scenario", "Terrain", "ObjectSpec", "ThreatSpec", "load_scenario", "parse_scenario", "parse_scenario_text",
    "scenario_to_toml", "save_scenario", "scenario_names", "scenario_path", "OBJECT_KINDS", "SCENARIO_DIR",
]

OBJECT_KINDS = ("building", "box", "wall", "tree", "bush", "rock")
#: Object kinds that give cover (taller than the robot, block sight).
COVER_KINDS = ("building", "box", "wall", "tree", "bush")


def _bundled_dir() -> Path:
    """The folder of the bundled scenario files.

    A source checkout (an editable install, or the repository on ``sys.path``) reads its
    own ``scenarios/`` folder, the one ``encomp._scenarios`` maps to in ``pyproject.toml``:
    the package name could resolve through another checkout's editable install. Anywhere
    else (an installed wheel) the files are the package data of ``encomp._scenarios``.
    """
    root = Path(__file__).resolve().parents[2]
    if (root / "pyproject.toml").is_file() and (root / "scenarios" / "__init__.py").is_file():
        return root / "scenarios"
    return Path(str(importlib.resources.files("encomp._scenarios")))


#: Folder of the bundled scenarios (``<name>.toml``), see :func:`scenario_names`.
SCENARIO_DIR = _bundled_dir()


@dataclass(frozen=True)
class Terrain:
    kind: str = "flat"
    seed: int = 0
    n_hills: int = 0
    amplitude_m: float = 0.0
    sigma_m: tuple[float, float] = (8.0, 20.0)
    resolution_m: float = 1.0
    #: explicit Gaussian hills ``(x_m, y_m, sigma_m, amplitude_m)`` added to the random ones
    hills: tuple[tuple[float, float, float, float], ...] = ()


@dataclass(frozen=True)
class ObjectSpec:
    """One object. ``size`` = (length_x, width_y, height) for box-like kinds; for round
    kinds the radius and height fields are used. All metres; yaw in degrees."""

    kind: str
    center: tuple[float, float]
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    radius_m: float = 0.0
    height_m: float = 0.0
    trunk_radius_m: float = 0.0
    trunk_height_m: float = 0.0
    canopy_radius_m: float = 0.0
    canopy_base_m: float = 0.0

    @property
    def is_box(self) -> bool:
        return self.kind in ("building", "box", "wall")

    @property
    def footprint_radius_m(self) -> float:
        """Radius of the solid part at robot height (trunk for trees)."""
        if self.is_box:
            return 0.5 * math.hypot(self.size[0], self.size[1])
        if self.kind == "tree":
            return self.trunk_radius_m
        return self.radius_m

    @property
    def top_m(self) -> float:
        """Height of the top above the base, m."""
        if self.is_box:
            return self.size[2]
        if self.kind == "tree":
            return self.trunk_height_m + self.canopy_radius_m
        return self.height_m


@dataclass(frozen=True)
class ThreatSpec:
    """A threat: static (one waypoint) or patrolling a closed loop of waypoints."""

    waypoints: tuple[tuple[float, float], ...]
    speed_mps: float = 0.0
    eye_height_m: float = 1.7
    range_m: float = 60.0
    fov_deg: float = 360.0
    heading_deg: float = 0.0
    detection_time_s: float = 2.0

    @property
    def is_static(self) -> bool:
        return len(self.waypoints) == 1 or self.speed_mps == 0.0

    def position_at(self, t_s: float) -> tuple[np.ndarray, float]:
        """``(xy, heading_rad)`` at time ``t_s`` (patrols loop through the waypoints)."""
        wp = np.asarray(self.waypoints, dtype=float)
        if self.is_static:
            return wp[0].copy(), math.radians(self.heading_deg)
        loop = np.vstack([wp, wp[:1]])
        seg = np.diff(loop, axis=0)
        lens = np.hypot(seg[:, 0], seg[:, 1])
        total = float(lens.sum())
        s = (self.speed_mps * t_s) % total
        k = int(np.searchsorted(np.cumsum(lens), s, side="right"))
        k = min(k, len(lens) - 1)
        s0 = float(np.cumsum(lens)[k] - lens[k])
        frac = (s - s0) / lens[k] if lens[k] > 0 else 0.0
        xy = loop[k] + frac * seg[k]
        return xy, math.atan2(seg[k, 1], seg[k, 0])


@dataclass(frozen=True)
class Scenario:
    name: str
    seed: int
    time_limit_s: float
    bounds_m: tuple[float, float, float, float]
    terrain: Terrain
    objects: tuple[ObjectSpec, ...]
    threats: tuple[ThreatSpec, ...]
    start: Pose2
    goal_xy: tuple[float, float]
    goal_tolerance_m: float = 1.5
    covert_route: tuple[tuple[float, float], ...] = ()
    source: str = "<memory>"
    extra: dict = field(default_factory=dict, compare=False)
    description: str = ""

    @property
    def size_m(self) -> tuple[float, float]:
        return (self.bounds_m[2] - self.bounds_m[0], self.bounds_m[3] - self.bounds_m[1])

    def in_bounds(self, xy, margin_m: float = 0.0) -> bool:
        x0, y0, x1, y1 = self.bounds_m
        return x0 + margin_m <= xy[0] <= x1 - margin_m and y0 + margin_m <= xy[1] <= y1 - margin_m


# ----------------------------------------------------------------------------- parsing
class _Reader:
    def __init__(self, file: str):
        self.file = file

    def fail(self, fld: str, msg: str) -> ScenarioError:
        return ScenarioError(self.file, fld, msg)

    def table(self, d: dict, key: str, fld: str, required: bool = True) -> dict:
        if key not in d:
            if required:
                raise self.fail(fld, "missing required table")
            return {}
        v = d[key]
        if not isinstance(v, dict):
            raise self.fail(fld, f"must be a table, got {v!r}")
        return v

    def number(self, d: dict, key: str, fld: str, default: Any = ..., lo: float | None = None,
               positive: bool = False, nonneg: bool = False) -> float:
        if key not in d:
            if default is ...:
                raise self.fail(fld, "missing required key")
            return default
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.fail(fld, f"must be a finite number, got {v!r}")
        if positive and v <= 0:
            raise self.fail(fld, f"must be > 0, got {v!r}")
        if nonneg and v < 0:
            raise self.fail(fld, f"must be >= 0, got {v!r}")
        if lo is not None and v < lo:
            raise self.fail(fld, f"must be >= {lo}, got {v!r}")
        return float(v)

    def integer(self, d: dict, key: str, fld: str, default: Any = ...) -> int:
        if key not in d:
            if default is ...:
                raise self.fail(fld, "missing required key")
            return default
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(fld, f"must be an integer, got {v!r}")
        return int(v)

    def vec(self, d: dict, key: str, fld: str, n: int | tuple[int, ...], default: Any = ...,
            positive: bool = False) -> tuple[float, ...]:
        if key not in d:
            if default is ...:
                raise self.fail(fld, "missing required key")
            return default
        v = d[key]
        ns = (n,) if isinstance(n, int) else n
        if not isinstance(v, list) or len(v) not in ns or any(
            isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) for x in v
        ):
            raise self.fail(fld, f"must be a list of {' or '.join(map(str, ns))} finite numbers, got {v!r}")
        if positive and any(x <= 0 for x in v):
            raise self.fail(fld, f"entries must be > 0, got {v!r}")
        return tuple(float(x) for x in v)

    def check_keys(self, d: dict, allowed: set[str], fld: str) -> None:
        for k in d:
            if k not in allowed:
                raise self.fail(f"{fld}.{k}" if fld else k, f"unknown key (allowed: {', '.join(sorted(allowed))})")


_TOP_KEYS = {"name", "seed", "time_limit_s", "world", "robot", "objects", "threats", "description", "reference"}


def parse_scenario(data: dict, source: str = "<memory>") -> Scenario:
    """Validate a scenario given as a parsed TOML dict."""
    r = _Reader(source)
    r.check_keys(data, _TOP_KEYS, "")
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise r.fail("name", f"must be a string, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise r.fail("description", f"must be a string, got {description!r}")
    seed = r.integer(data, "seed", "seed", default=0)
    time_limit_s = r.number(data, "time_limit_s", "time_limit_s", default=180.0, positive=True)

    world = r.table(data, "world", "world")
    r.check_keys(world, {"bounds_m", "terrain"}, "world")
    bounds = r.vec(world, "bounds_m", "world.bounds_m", 4)
    if not (bounds[2] > bounds[0] and bounds[3] > bounds[1]):
        raise r.fail("world.bounds_m", f"needs x_max > x_min and y_max > y_min, got {list(bounds)}")
    t = r.table(world, "terrain", "world.terrain", required=False)
    r.check_keys(t, {"kind", "seed", "n_hills", "amplitude_m", "sigma_m", "resolution_m", "hills"}, "world.terrain")
    kind = t.get("kind", "flat")
    if kind not in ("flat", "hills"):
        raise r.fail("world.terrain.kind", f"must be 'flat' or 'hills', got {kind!r}")
    terrain = Terrain(
        kind=kind,
        seed=r.integer(t, "seed", "world.terrain.seed", default=0),
        n_hills=r.integer(t, "n_hills", "world.terrain.n_hills", default=10 if kind == "hills" else 0),
        amplitude_m=r.number(t, "amplitude_m", "world.terrain.amplitude_m", default=2.0 if kind == "hills" else 0.0, nonneg=True),
        sigma_m=r.vec(t, "sigma_m", "world.terrain.sigma_m", 2, default=(8.0, 20.0), positive=True),
        resolution_m=r.number(t, "resolution_m", "world.terrain.resolution_m", default=1.0, positive=True),
        hills=tuple(r.vec({"h": h}, "h", f"world.terrain.hills[{i}]", 4) for i, h in enumerate(t.get("hills", []))),
    )
    for i, h in enumerate(terrain.hills):
        if h[2] <= 0:
            raise r.fail(f"world.terrain.hills[{i}]", f"sigma_m (3rd entry) must be > 0, got {h[2]}")
    if terrain.n_hills < 0:
        raise r.fail("world.terrain.n_hills", f"must be >= 0, got {terrain.n_hills}")

    robot = r.table(data, "robot", "robot")
    r.check_keys(robot, {"start", "goal", "goal_tolerance_m"}, "robot")
    start_v = r.vec(robot, "start", "robot.start", (2, 3))
    start = Pose2(*start_v) if len(start_v) == 3 else Pose2(start_v[0], start_v[1], 0.0)
    goal = r.vec(robot, "goal", "robot.goal", 2)
    tol = r.number(robot, "goal_tolerance_m", "robot.goal_tolerance_m", default=1.5, positive=True)
    box = (bounds[0], bounds[1], bounds[2], bounds[3])

    def inside(xy, fld):
        if not (box[0] <= xy[0] <= box[2] and box[1] <= xy[1] <= box[3]):
            raise r.fail(fld, f"{list(xy)} is outside the world bounds {list(box)}")

    inside(start_v[:2], "robot.start")
    inside(goal, "robot.goal")

    objs_raw = data.get("objects", [])
    if not isinstance(objs_raw, list):
        raise r.fail("objects", f"must be an array of tables, got {objs_raw!r}")
    objects = []
    for k, o in enumerate(objs_raw):
        f = f"objects[{k}]"
        if not isinstance(o, dict):
            raise r.fail(f, f"must be a table, got {o!r}")
        okind = o.get("kind")
        if okind not in OBJECT_KINDS:
            raise r.fail(f"{f}.kind", f"must be one of {', '.join(OBJECT_KINDS)}, got {okind!r}")
        center = r.vec(o, "center", f"{f}.center", 2)
        inside(center, f"{f}.center")
        if okind in ("building", "box", "wall"):
            r.check_keys(o, {"kind", "center", "size", "yaw_deg"}, f)
            objects.append(ObjectSpec(okind, center, size=r.vec(o, "size", f"{f}.size", 3, positive=True),
                                      yaw_deg=r.number(o, "yaw_deg", f"{f}.yaw_deg", default=0.0)))
        elif okind == "tree":
            r.check_keys(o, {"kind", "center", "trunk_radius_m", "trunk_height_m", "canopy_radius_m", "canopy_base_m"}, f)
            tr = r.number(o, "trunk_radius_m", f"{f}.trunk_radius_m", default=0.3, positive=True)
            th = r.number(o, "trunk_height_m", f"{f}.trunk_height_m", default=5.0, positive=True)
            cr = r.number(o, "canopy_radius_m", f"{f}.canopy_radius_m", default=2.5, nonneg=True)
            cb = r.number(o, "canopy_base_m", f"{f}.canopy_base_m", default=max(th - cr, 2.5), nonneg=True)
            objects.append(ObjectSpec(okind, center, trunk_radius_m=tr, trunk_height_m=th,
                                      canopy_radius_m=cr, canopy_base_m=cb))
        else:
            r.check_keys(o, {"kind", "center", "radius_m", "height_m"}, f)
            objects.append(ObjectSpec(okind, center,
                                      radius_m=r.number(o, "radius_m", f"{f}.radius_m", positive=True),
                                      height_m=r.number(o, "height_m", f"{f}.height_m", positive=True)))

    thr_raw = data.get("threats", [])
    if not isinstance(thr_raw, list) or not thr_raw:
        raise r.fail("threats", "must be a non-empty array of tables")
    threats = []
    for k, tdict in enumerate(thr_raw):
        f = f"threats[{k}]"
        if not isinstance(tdict, dict):
            raise r.fail(f, f"must be a table, got {tdict!r}")
        r.check_keys(tdict, {"position", "waypoints", "speed_mps", "eye_height_m", "range_m", "fov_deg",
                             "heading_deg", "detection_time_s"}, f)
        if ("position" in tdict) == ("waypoints" in tdict):
            raise r.fail(f, "needs exactly one of 'position' or 'waypoints'")
        if "position" in tdict:
            wps = (r.vec(tdict, "position", f"{f}.position", 2),)
            inside(wps[0], f"{f}.position")
            speed = 0.0
        else:
            raw = tdict["waypoints"]
            if not isinstance(raw, list) or len(raw) < 2:
                raise r.fail(f"{f}.waypoints", f"must list at least 2 [x, y] points, got {raw!r}")
            wps = tuple(r.vec({"w": w}, "w", f"{f}.waypoints[{i}]", 2) for i, w in enumerate(raw))
            for i, w in enumerate(wps):
                inside(w, f"{f}.waypoints[{i}]")
            speed = r.number(tdict, "speed_mps", f"{f}.speed_mps", default=1.0, positive=True)
        fov = r.number(tdict, "fov_deg", f"{f}.fov_deg", default=360.0, positive=True)
        if fov > 360:
            raise r.fail(f"{f}.fov_deg", f"must be in (0, 360], got {fov}")
        threats.append(ThreatSpec(
            waypoints=wps, speed_mps=speed,
            eye_height_m=r.number(tdict, "eye_height_m", f"{f}.eye_height_m", default=1.7, positive=True),
            range_m=r.number(tdict, "range_m", f"{f}.range_m", default=60.0, positive=True),
            fov_deg=fov,
            heading_deg=r.number(tdict, "heading_deg", f"{f}.heading_deg", default=0.0),
            detection_time_s=r.number(tdict, "detection_time_s", f"{f}.detection_time_s", default=2.0, positive=True),
        ))

    ref = r.table(data, "reference", "reference", required=False)
    r.check_keys(ref, {"covert_route"}, "reference")
    route_raw = ref.get("covert_route", [])
    if not isinstance(route_raw, list):
        raise r.fail("reference.covert_route", f"must be a list of [x, y] points, got {route_raw!r}")
    route = tuple(r.vec({"w": w}, "w", f"reference.covert_route[{i}]", 2) for i, w in enumerate(route_raw))

    scn = Scenario(name=name, seed=seed, time_limit_s=time_limit_s, bounds_m=bounds, terrain=terrain,
                   objects=tuple(objects), threats=tuple(threats), start=start, goal_xy=goal,
                   goal_tolerance_m=tol, covert_route=route, source=source, description=description)
    # start/goal inside an object: the robot could never be there
    for fld, xy in (("robot.start", start_v[:2]), ("robot.goal", goal)):
        k = point_in_objects(scn.objects, np.asarray(xy), clearance_m=0.0)
        if k >= 0:
            raise r.fail(fld, f"{list(xy)} lies inside objects[{k}] ({scn.objects[k].kind})")
    return scn


def scenario_names() -> list[str]:
    """Names of the bundled scenarios (``forest``, ``mixed``, ``urban``), sorted."""
    return sorted(q.stem for q in SCENARIO_DIR.glob("*.toml"))


def scenario_path(name_or_path: str | Path) -> Path:
    """Resolve a scenario name (``urban``) or a file path to a path.

    A ``.toml`` suffix or an existing path is taken as a file (it need not exist yet);
    anything else must be a bundled name. Raises :class:`ScenarioError` naming the
    argument and the known names when it is neither."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    cand = SCENARIO_DIR / f"{name_or_path}.toml"
    if cand.is_file():
        return cand
    raise ScenarioError(str(name_or_path), "<file>",
                        f"no such scenario file or name (known names: {', '.join(scenario_names())})")


def parse_scenario_text(text: str, source: str = "<memory>") -> Scenario:
    """Validate a scenario given as TOML text; ``source`` names it in errors (and
    becomes ``Scenario.source``; the ``name`` defaults to its stem). Raises
    :class:`ScenarioError` (field ``<toml>`` for malformed TOML)."""
    if not isinstance(text, str):
        raise ScenarioError(source, "<toml>", f"must be TOML text (str), got {type(text).__name__}")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, "<toml>", f"malformed TOML: {exc}") from None
    return parse_scenario(data, source=source)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario from a TOML file or a bundled name (urban, forest, mixed).
    Raises :class:`ScenarioError` naming the file, the field and the bad value."""
    path = scenario_path(name_or_path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(str(path), "<file>", f"cannot read: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(str(path), "<toml>", f"malformed TOML: {exc}") from None
    return parse_scenario_text(text, source=str(path))


# ----------------------------------------------------------------------------- writing
def _toml_str(s: str, source: str, fld: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped."""
    out = []
    for ch in s:
        c = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif c < 0x20 or c == 0x7F:
            out.append(f"\\u{c:04x}")
        elif 0xD800 <= c <= 0xDFFF:
            raise ScenarioError(source, fld, f"cannot be written as TOML (lone surrogate U+{c:04X}): {s!r}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _num(x: float) -> str:
    """A float as TOML, exact: ``repr`` parses back to the same double."""
    return repr(float(x))


def _vec(v) -> str:
    return "[" + ", ".join(_num(x) for x in v) + "]"


def _vecs(vs) -> str:
    return "[" + ", ".join(_vec(v) for v in vs) + "]"


def _first_difference(a, b, fld: str) -> tuple[str, Any] | None:
    """The first field (dotted, with indices) where ``a`` and ``b`` differ, and ``a``'s value."""
    if dataclasses.is_dataclass(a) and type(a) is type(b):
        for f in dataclasses.fields(a):
            if f.compare:
                d = _first_difference(getattr(a, f.name), getattr(b, f.name), f"{fld}.{f.name}" if fld else f.name)
                if d is not None:
                    return d
        return None
    if isinstance(a, tuple) and isinstance(b, tuple) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            d = _first_difference(x, y, f"{fld}[{i}]")
            if d is not None:
                return d
        return None
    return None if a == b else (fld, a)


def scenario_to_toml(scn: Scenario) -> str:
    """The scenario as TOML text in the schema of this module.

    Every field is written (no defaults relied on) and floats as ``repr``, so
    ``parse_scenario_text(scenario_to_toml(scn), scn.source) == scn`` exactly; the text
    is checked that way before it is returned. Raises :class:`ScenarioError` naming
    the field when ``scn`` has something the schema cannot express (e.g. a patrol
    of one waypoint, a threat with several waypoints and speed 0, a radius on a
    building) or would not load (an invalid scenario).
    """
    src = scn.source
    L = [f"name = {_toml_str(scn.name, src, 'name')}"]
    if scn.description:
        L.append(f"description = {_toml_str(scn.description, src, 'description')}")
    L += [f"seed = {int(scn.seed)}", f"time_limit_s = {_num(scn.time_limit_s)}", "",
          "[world]", f"bounds_m = {_vec(scn.bounds_m)}", "", "[world.terrain]"]
    t = scn.terrain
    L += [f"kind = {_toml_str(t.kind, src, 'world.terrain.kind')}", f"seed = {int(t.seed)}",
          f"n_hills = {int(t.n_hills)}", f"amplitude_m = {_num(t.amplitude_m)}", f"sigma_m = {_vec(t.sigma_m)}",
          f"resolution_m = {_num(t.resolution_m)}", f"hills = {_vecs(t.hills)}", "",
          "[robot]", f"start = {_vec((scn.start.x_m, scn.start.y_m, scn.start.yaw_rad))}",
          f"goal = {_vec(scn.goal_xy)}", f"goal_tolerance_m = {_num(scn.goal_tolerance_m)}"]
    if scn.covert_route:
        L += ["", "[reference]", f"covert_route = {_vecs(scn.covert_route)}"]
    for k, th in enumerate(scn.threats):
        L += ["", "[[threats]]"]
        if len(th.waypoints) == 1 and th.speed_mps == 0.0:
            L.append(f"position = {_vec(th.waypoints[0])}")
        elif len(th.waypoints) >= 2 and th.speed_mps > 0.0:
            L += [f"waypoints = {_vecs(th.waypoints)}", f"speed_mps = {_num(th.speed_mps)}"]
        else:
            raise ScenarioError(src, f"threats[{k}]", "cannot be written: a static threat has one waypoint and "
                                f"speed 0, a patrol >= 2 waypoints and speed > 0; got {len(th.waypoints)} "
                                f"waypoint(s) at speed_mps={th.speed_mps!r}")
        L += [f"eye_height_m = {_num(th.eye_height_m)}", f"range_m = {_num(th.range_m)}",
              f"fov_deg = {_num(th.fov_deg)}", f"heading_deg = {_num(th.heading_deg)}",
              f"detection_time_s = {_num(th.detection_time_s)}"]
    for k, o in enumerate(scn.objects):
        L += ["", "[[objects]]", f"kind = {_toml_str(o.kind, src, f'objects[{k}].kind')}", f"center = {_vec(o.center)}"]
        if o.kind in ("building", "box", "wall"):
            L += [f"size = {_vec(o.size)}", f"yaw_deg = {_num(o.yaw_deg)}"]
        elif o.kind == "tree":
            L += [f"trunk_radius_m = {_num(o.trunk_radius_m)}", f"trunk_height_m = {_num(o.trunk_height_m)}",
                  f"canopy_radius_m = {_num(o.canopy_radius_m)}", f"canopy_base_m = {_num(o.canopy_base_m)}"]
        else:
            L += [f"radius_m = {_num(o.radius_m)}", f"height_m = {_num(o.height_m)}"]
    text = "\n".join(L) + "\n"
    back = parse_scenario_text(text, source=src)
    if back != scn:
        fld, val = _first_difference(scn, back, "") or ("<scenario>", scn)
        raise ScenarioError(src, fld, f"cannot be written to TOML exactly (the schema has no place for {val!r})")
    return text


def save_scenario(scn: Scenario, path: str | Path) -> Path:
    """Write ``scn`` to ``path`` as TOML (:func:`scenario_to_toml`), atomically; returns
    the path. ``load_scenario(path)`` gives ``scn`` back, with ``source`` the path."""
    path = Path(path)
    text = scenario_to_toml(scn)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, text)
