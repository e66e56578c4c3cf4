"""Frozen, validated configuration of the perception stage (stage layer).

The settings a user sets for a robot, a sensor or a kind of scene; the tuned constants of each
algorithm live beside it, each with the reason for its value. Defaults were validated on the
synthetic and simulated scenes (see ``tests/perception`` and ``encomp.evaluation.perception``,
whose figures below are cover IoU / false cover on the bundled scenarios, seed 0).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, fields, is_dataclass, replace

from encomp._validate import check_fields, in_range, non_negative, positive, positive_int
from encomp.errors import ConfigError, InputError

__all__ = ["GroundConfig", "ClusterConfig", "CoverConfig", "TraversabilityConfig", "PerceptionConfig", "config_with"]


def _positive_or_inf(owner: str, name: str, value) -> None:
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{owner}.{name} must be a number, got {value!r}") from None
    if not f > 0:  # inf allowed, NaN rejected
        raise ConfigError(f"{owner}.{name} must be > 0 (inf allowed), got {value!r}")


@dataclass(frozen=True)
class GroundConfig:
    """Ground segmentation: a local lowest-point surface, not a global plane
    (:func:`~encomp.perception.segment_ground`).

    Limitation: terrain steeper than ``cone_slope_deg`` over several metres is partly cut
    (its upper part reads as objects); raise it for steep terrain at the cost of missing
    canopies and facades whose base is shadowed.

    Attributes:
        cell_m: ground-surface cell size, m.
        cone_slope_deg: slope-cone test (Vosselman 2000): a cell lying above some observed
            cell by more than ``0.3 m + tan(cone_slope)·distance`` is not ground; must exceed
            the steepest terrain slope (steeper terrain is cut), deg. The fused map runs the
            same test on its fused ground: a cell above the cone of the fused ground around it
            has a wrong ground (unknown in the fused map: its traversability comes from the
            cells around it; measured on forest seed 0 at 40 s: it flags 994 cells, every one
            more than 0.3 m above the true ground; blocked cells more than 1.5 m from any true
            object footprint 1,182 → 846). 90 disables both.
        max_extent_m: largest span (x, y or z) of one cloud, m; a wider cloud is
            an input error unless the caller crops it (``process_scan(bounds_xy_m=...)``,
            which :class:`~encomp.perception.FusedMap` and ``maps_from_points`` do).
        sensor_height_m: LiDAR height above the ground under the robot, m; gives the sensor's
            z when only the robot's pose is known (:meth:`~encomp.perception.FusedMap.update`).
        fused_spread_m: the fused map's ground (``build_layers``): a cell whose ground points,
            over all fused scans, span more than this takes the lowest of them instead of their
            mean, m. Ground labels err upwards only (a canopy's underside taken for ground in a
            scan that did not see the ground under it), so the lowest is the one seen right.
            ``inf`` disables. Measured on forest seed 0 at 40 s (Navigator): 524 of the 539
            cells it changes had a mean more than 0.3 m above the true ground.

    Raises:
        ConfigError: a field out of range (the message names it and the value).
    """

    cell_m: float = 1.0
    cone_slope_deg: float = 20.0
    max_extent_m: float = 2000.0
    sensor_height_m: float = 0.6
    fused_spread_m: float = 0.3

    def __post_init__(self) -> None:
        v = self.fused_spread_m
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:  # inf allowed (off)
            raise ConfigError(f"GroundConfig.fused_spread_m must be > 0 (inf disables), got {v!r}")
        check_fields(self, cell_m=positive, max_extent_m=positive, sensor_height_m=positive,
                     cone_slope_deg=(in_range, 1.0, 90.0))


@dataclass(frozen=True)
class ClusterConfig:
    """Euclidean cluster extraction of the non-ground points.

    ``method="voxel"`` (default): sparse-voxel connected components (26
    neighbours) on an anisotropic voxel grid, a numba union-find; two points
    join when their voxels touch, i.e. a Euclidean clustering with a
    tolerance of one voxel. The taller z voxel bridges the vertical gaps
    between a spinning LiDAR's rings at range. ``method="dbscan"``: Open3D's
    ``cluster_dbscan`` (radius 0.6 m, 3 points) after a half-``voxel_xy_m`` voxel
    downsample (the labels are carried back to every point), the paper's stand-in
    for PCL; about 80 times slower.

    Only non-ground points between ``min_height_m`` and ``max_height_m`` above
    the local ground are clustered; the others get label ``-1`` (never cover).

    Attributes:
        method: ``"voxel"`` or ``"dbscan"``.
        voxel_xy_m, voxel_z_m: voxel edge along x/y and along z, m.
        min_height_m: lower points are low clutter (grass, curbs, and ground on
            slopes the surface estimate left a little above tolerance): they would
            bridge a trunk or a bush to the ground around it, m. They still count
            as obstacles for traversability.
        max_height_m: higher points are overhang (canopies, eaves): in a forest the
            canopies join every tree into one cluster whose bounding box is so
            large that its density fails ``d_min`` (measured: the forest's bushes
            were lost that way). They still count for the height map. ``inf``
            clusters everything (the paper).

    Raises:
        ConfigError: a field out of range (the message names it and the value).
    """

    method: str = "voxel"
    voxel_xy_m: float = 0.5
    voxel_z_m: float = 1.0
    min_height_m: float = 0.3
    max_height_m: float = 3.0

    def __post_init__(self) -> None:
        if self.method not in ("voxel", "dbscan"):
            raise ConfigError(f"ClusterConfig.method must be 'voxel' or 'dbscan', got {self.method!r}")
        check_fields(self, voxel_xy_m=positive, voxel_z_m=positive, min_height_m=non_negative)
        try:
            hi = float(self.max_height_m)
        except (TypeError, ValueError):
            raise ConfigError(f"ClusterConfig.max_height_m must be a number, got {self.max_height_m!r}") from None
        if not hi > self.min_height_m:  # inf allowed, NaN rejected
            raise ConfigError(f"ClusterConfig.max_height_m must exceed min_height_m={self.min_height_m} "
                              f"(inf allowed), got {self.max_height_m!r}")


@dataclass(frozen=True)
class CoverConfig:
    """The paper's cover criteria ``h_j ≥ h_min, d_j ≥ d_min, v_j ≥ v_min``, two guards, and the
    shape extensions of a LiDAR that sees only the near face of an object.

    ``h_j = max z − min z``, ``v_j = Δx·Δy·h_j`` (axis-aligned bounding box),
    ``d_j = |C_j| / v_j`` (points per m³; ``inf`` when ``v_j = 0``).

    Attributes:
        h_min_m: minimum cluster height, m. Default 0.5 m: taller than the robot.
        d_min_per_m3: minimum point density, points/m³. Kept low because a
            spinning LiDAR's density falls with range² (a wall at 50 m has
            rings 1.1 m apart); the point and height tests reject stray points.
        v_min_m3: minimum bounding-box volume, m³ (a 0.3 m trunk seen from one
            side, 1 m tall, is about 0.05 m³; a 5 cm pole is not cover).
        min_points: clusters with fewer points are noise, never cover.
        max_base_height_m: the cluster's lowest point must be within this height of the
            local ground, so an overhanging canopy with no trunk under it (the robot can be
            seen beneath it) is not cover, m. ``inf`` disables it (the paper's literal rule).
        band_m: points higher than this above the local ground do not enter the cover
            density ``c_ij`` (numerator nor denominator), so a cell under a canopy is not
            cover, and a wall cell is 1, m. ``inf`` gives the paper's literal ``c_ij`` over all
            points.
        column_max_radius_m: sub-cell footprints of thin round objects (trunks, poles), when
            the sensor position is known (:mod:`encomp.perception.columns`): a circle of at most
            this radius fitted to a small group of band cover points, centred beyond them,
            enters the cover map as its disc instead of its points, m. A LiDAR's points of a
            trunk's face land in every cell the face crosses, including cells the trunk barely
            touches. 0 disables it. Default 0.6 m: trunks (0.2–0.45 m in the scenarios), not
            bushes. Measured (cover IoU urban / forest / mixed): 0 → 0.844 / 0.543 / 0.620,
            0.6 → 0.844 / 0.606 / 0.668; 1.6 (round bushes too) → 0.838 / 0.644 / 0.700 with
            box corners fitted as discs in town.
        overhang_reach_m: when the sensor position is known, a ground return whose ray passed
            *under* a cover point of its firing column, at most this much nearer to the sensor,
            lies under the object's overhang, inside its footprint (the ground under a bush's
            bulge): it stays ground and counts as a cover point (:mod:`encomp.perception.overhang`),
            m. 0 disables it. Measured on the simulated routes: 97 % of the flagged returns lie
            inside a true footprint; reach 1.5 / 0.8 / 0.5 m → forest IoU 0.696 / 0.714 / 0.703
            with false cover 3.09 / 2.39 / 2.00 %, mixed 0.745 / 0.737 / 0.723.
        round_max_radius_m: shape completion of round cover objects (bushes, shrubs, drums)
            when the sensor position is known (:mod:`encomp.perception.round_objects`): a circle
            of radius 0.3 m to this fitted to the near arc of a cover cluster's outline is the
            object's footprint, stamped as cover, m. *Assumption*: a piece whose points fit a
            circle well is the near arc of a round object. 0 disables it; 2.5 m suits the
            simulated worlds (bushes 0.6–1.8 m). Measured (off → on): urban 0.849 / 0.28 % →
            0.851 / 0.28 %, forest 0.693 / 1.65 % → 0.774 / 1.66 %, mixed 0.731 / 0.48 % →
            0.780 / 0.48 %; on generated worlds (``encomp.sim.generate``, straight route, 8
            scans) forest-1 0.445 / 5.10 % → 0.480 / 5.46 %, mixed-2 0.398 / 2.80 % → 0.414 /
            2.88 % (the false cover it adds: canopies over a wrongly high ground that pass every
            test). The fits on the forest route: 63 bushes and 1 canopy, centre error median
            0.05 m, radius median 0.055 m short. Cost: about +0.3 ms in ``perception_ms``.
        h_top_base_max_m: a cluster whose lowest point lies at most this above the local
            ground also passes the height test when its *top* lies at least ``h_min_m`` above
            the ground (``base + h_j ≥ h_min``), m: a bush seen over another, or whose foot the
            ground segmentation took, shows only its rings above ``ClusterConfig.min_height_m``
            (measured on the forest route: fragments 0.33–0.8 m above ground of bushes 1.2–1.7 m
            tall, ``h_j`` 0.4–0.48 m). Rocks 0.5–0.8 m tall pass it too; 0 turns it off where
            they should not count as cover. Measured: forest 0.816 / 0.94 % → 0.826 / 1.07 %,
            mixed 0.824 → 0.828, urban unchanged.
        cell_base_max_m: in fused maps, a cell whose lowest cover return lies more than this
            above the lowest fused ground within 1.5 m of it is not cover, m: a canopy seen from
            30–90 m over a wrongly high ground estimate of that scan passes
            ``max_base_height_m`` against that scan's ground (on the forest route 86 of the 87
            false cover cells more than a cell from any cover object lay under canopies, their
            returns 2.7–4.8 m above the true ground). Canopy bases in the scenarios are 2.2 m
            and more above the ground; 1.0 / 1.5 m also removed bush cells (forest IoU 0.72 /
            0.79 against 0.808 at 2.5 m). ``inf`` disables it (for vegetation whose cover is
            that high off the ground).
        facade_link_m: a facade seen at a grazing angle from afar falls apart into single
            vertical columns of returns 1–1.5 m apart, each too thin for ``v_min_m3``. Clusters
            that fail only the volume test and whose xy centres lie within this of each other
            are linked; three or more on a line (RMS 0.1 m) are cover, m. Measured on the mixed
            route: 38 such clusters along two building faces in the first scan; 2.0 m: mixed
            IoU 0.780 → 0.815, urban 0.851 → 0.881, forest unchanged, false cover 0.48 → 0.51 %
            (mixed). 0 disables it (a row of thin posts on a line is linked too).

    Raises:
        ConfigError: a field out of range (the message names it and the value).
    """

    h_min_m: float = 0.5
    d_min_per_m3: float = 0.5
    v_min_m3: float = 0.03
    min_points: int = 3
    max_base_height_m: float = 1.0
    band_m: float = 2.0
    column_max_radius_m: float = 0.6
    overhang_reach_m: float = 0.8
    round_max_radius_m: float = 2.5
    h_top_base_max_m: float = 0.4
    cell_base_max_m: float = 2.5
    facade_link_m: float = 2.0

    def __post_init__(self) -> None:
        check_fields(self, h_min_m=non_negative, d_min_per_m3=non_negative, v_min_m3=non_negative,
                     min_points=positive_int, column_max_radius_m=non_negative, overhang_reach_m=non_negative,
                     round_max_radius_m=non_negative, h_top_base_max_m=non_negative, facade_link_m=non_negative)
        for name in ("max_base_height_m", "band_m", "cell_base_max_m"):
            _positive_or_inf("CoverConfig", name, getattr(self, name))


@dataclass(frozen=True)
class TraversabilityConfig:
    """Height-step and slope test at the robot's radius (Jackal-class defaults).

    A cell is blocked when a non-ground point between ``step_max_m`` and
    ``robot_height_m + clearance_m`` above the local ground falls in it (an
    obstacle the body would hit; canopy above that is ignored) or when the
    ground slope measured across the robot's diameter exceeds
    ``max_slope_deg``. Blocked cells are inflated by ``robot_radius_m``. In the fused
    map, an obstacle counts only when its lowest return lies at most ``robot_height_m +
    clearance_m`` above the fused ground: an obstacle's height is measured per scan against
    that scan's ground, and where a scan took a canopy's underside for ground, the canopy a
    metre above read as a body-height obstacle (measured on forest seed 0 at 40 s: phantom
    blocked cells 846 → 737).

    Attributes:
        robot_radius_m: robot footprint radius, m.
        robot_height_m: robot height, m.
        clearance_m: extra head room above the robot, m.
        step_max_m: highest step the robot climbs (the paper's ``h_max``), m.
        max_slope_deg: steepest slope the robot drives, deg.
        cover_blocks: cells labelled cover (``cover ≥ PerceptionConfig.shelter_cover_min``)
            are blocked too: a cover object is a solid at least ``h_min_m`` tall; the
            interior of a bush whose only returns were taken for ground (its top,
            the ground under its rim) read as traversable without it (measured:
            38 of 315 bush-footprint cells on the mixed route). Trade-off, measured
            on the forest route: traversable cells inside a solid 3.7 → 2.4 %,
            falsely blocked free cells 3.39 → 4.48 % (false cover cells, inflated); off for a
            robot that may push through foliage. Only in
            :func:`~encomp.perception.layers.build_layers` (the cover map is needed).
        completion_blocks: with ``cover_blocks``, whether the cover points added by round-object
            completion (``CoverConfig.round_max_radius_m``: the disc stamped over the unseen far
            half of a bush) count in the blocking test. ``False`` (default): a cell is blocked by
            the cover of its returns only, so the completed discs are cover in the cover layer
            but do not narrow corridors; the disc's far half is still blocked where a return
            says so. Measured on the routes (``encomp perception-diag``):
            the cover layer is the same; traversable cells inside true solids rise back to the
            level without completion (forest 1.54 → 1.83 %, mixed 1.62 → 1.92 %), truly free
            cells falsely blocked do not change (forest 2.76 %, mixed 0.32 %). ``True`` keeps
            the robot out of the unseen far halves too.

    Raises:
        ConfigError: a field out of range (the message names it and the value).
    """

    robot_radius_m: float = 0.3
    robot_height_m: float = 0.5
    clearance_m: float = 0.3
    step_max_m: float = 0.2
    max_slope_deg: float = 25.0
    cover_blocks: bool = True
    completion_blocks: bool = False

    def __post_init__(self) -> None:
        check_fields(self, robot_radius_m=non_negative, robot_height_m=positive, clearance_m=non_negative,
                     step_max_m=positive, max_slope_deg=(in_range, 0.0, 89.0))


@dataclass(frozen=True)
class PerceptionConfig:
    """All perception settings.

    Attributes:
        ground, cluster, cover, traversability: sub-configs (see each).
        shelter_radius_m: radius over which cover spreads into the shelter layer, m.
        shelter_cover_min: a cell with cover density at least this is a cover cell
            for the shelter layer (and for evaluation).

    Raises:
        ConfigError: a sub-config of the wrong type or a field out of range (the message
            names it and the value).
    """

    ground: GroundConfig = field(default_factory=GroundConfig)
    cluster: ClusterConfig = field(default_factory=ClusterConfig)
    cover: CoverConfig = field(default_factory=CoverConfig)
    traversability: TraversabilityConfig = field(default_factory=TraversabilityConfig)
    shelter_radius_m: float = 2.0
    shelter_cover_min: float = 0.5

    def __post_init__(self) -> None:
        for name, cls in (("ground", GroundConfig), ("cluster", ClusterConfig), ("cover", CoverConfig),
                          ("traversability", TraversabilityConfig)):
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"PerceptionConfig.{name} must be a {cls.__name__}, got {getattr(self, name)!r}")
        check_fields(self, shelter_radius_m=positive, shelter_cover_min=(in_range, 0.0, 1.0))


def config_with(cfg: PerceptionConfig, sets, arg: str = "perception override") -> PerceptionConfig:
    """``cfg`` with ``SUB.FIELD=VALUE`` (or top-level ``FIELD=VALUE``) overrides applied in order.

    ``VALUE`` is parsed as JSON (``2.5``, ``true``, ``[3, 5]``; a list becomes a tuple), else
    taken as a string; ``inf`` is infinity. ``sets`` is an iterable of strings (the CLI's
    repeatable ``--set``). Each value passes the sub-config's own validation. ``arg`` names
    the option or argument that carried the items in the messages.

    Raises:
        InputError: an item without ``=``, or a section or field ``PerceptionConfig`` does not
            have (the message names the item and the known names).
        ConfigError: a value the field rejects (the message names the item and the field).
    """
    if not isinstance(cfg, PerceptionConfig):
        raise InputError(f"cfg must be a PerceptionConfig, got {type(cfg).__name__}")
    if isinstance(sets, str):
        sets = [sets]
    top = {f.name: f for f in fields(PerceptionConfig)}
    for item in sets:
        if not isinstance(item, str) or "=" not in item:
            raise InputError(f"{arg} {item!r}: expected SUB.FIELD=VALUE (e.g. ground.cell_m=2.0)")
        key, _, val = item.partition("=")
        sub, _, fld = key.strip().partition(".")
        try:
            v = json.loads(val)
        except json.JSONDecodeError:
            v = val
        if v == "inf":
            v = float("inf")
        if isinstance(v, list):
            v = tuple(v)
        if sub not in top:
            raise InputError(f"{arg} {item!r}: PerceptionConfig has no field {sub!r} "
                             f"(fields: {sorted(top)})")
        part = getattr(cfg, sub)
        if fld:
            if not is_dataclass(part):
                raise InputError(f"{arg} {item!r}: PerceptionConfig.{sub} has no fields")
            names = sorted(f.name for f in fields(part))
            if fld not in names:
                raise InputError(f"{arg} {item!r}: {type(part).__name__} has no field {fld!r} "
                                 f"(fields: {names})")
        elif is_dataclass(part):
            raise InputError(f"{arg} {item!r}: give SUB.FIELD for the {sub!r} section")
        try:
            cfg = replace(cfg, **{sub: replace(part, **{fld: v})}) if fld else replace(cfg, **{sub: v})
        except ConfigError as exc:
            raise ConfigError(f"{arg} {item!r}: {exc}") from None
        except (TypeError, ValueError) as exc:  # a validator comparing a value of the wrong type
            raise ConfigError(f"{arg} {item!r}: bad value for {key.strip()} ({exc})") from None
    return cfg
