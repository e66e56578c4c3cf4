"""Frozen, validated configuration of the perception stage (stage layer).

Every threshold of the paper's "Finding Cover" section lives here, with the
defaults validated on the synthetic and simulated scenes (see
``tests/perception`` and ``encomp.evaluation.perception``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from encomp._validate import check_fields, in_range, non_negative, positive, positive_int
from encomp.errors import ConfigError

__all__ = ["GroundConfig", "ClusterConfig", "CoverConfig", "TraversabilityConfig", "PerceptionConfig"]


@dataclass(frozen=True)
class GroundConfig:
    """Ground segmentation: a local lowest-point surface, not a global plane.

    The cloud is binned on a ``cell_m`` grid of per-cell minima. A cell may
    define the surface when (1) its points span at most ``max_cell_spread_m``
    in z and (2) it passes a slope-cone test (no observed cell lower by more than
    ``dh0_m + tan(cone_slope)·distance``, Vosselman 2000). The
    other cells are filled from the nearest surviving cell, the surface is
    re-estimated as the mean of the points near it, and a point is ground when
    ``−max_below_m ≤ z − surface ≤ tolerance_m`` (bilinear surface).

    Limitation: terrain steeper than ``cone_slope_deg`` over several metres is
    partly cut (its upper part reads as objects); raise it for steep terrain
    at the cost of missing canopies and facades whose base is shadowed.

    Attributes:
        cell_m: ground-surface cell size, m.
        dh0_m: height an object cell must exceed the slope cone by, m.
        max_slope_deg: terrain slope assumed between a cell and the ground around it when
            the lowest-point surface is refined (the rise accepted across a cell), deg.
        cone_slope_deg: slope-cone test: a cell lying above some observed cell by
            more than ``dh0_m + tan(cone_slope)·distance`` is not ground; must
            exceed the steepest terrain slope (steeper terrain is cut), deg. 90 disables.
        max_cell_spread_m: a cell whose points span more than this in z (a
            facade whose base is shadowed, a trunk, foliage) never defines the
            surface; its ground is filled from the nearest flat ground cell, m.
        tolerance_m: a point within this height above the surface is ground, m.
        max_below_m: a point up to this far below the surface is ground (pits,
            noise); farther below, the surface estimate is wrong there (a facade
            seen over an obstacle, its base shadowed) and the point is not ground, m.
        max_extent_m: largest span (x, y or z) of one cloud, m; a wider cloud is
            an input error unless the caller crops it (``process_scan(bounds_xy_m=...)``,
            which :class:`~encomp.perception.FusedMap` and ``maps_from_points`` do).
        margin_m: how far beyond a map's bounds points are kept for ground estimation, m.
        refine_tolerance_m: points within this (plus the slope rise across a cell) of the
            lowest-point surface enter the per-cell mean that refines it, m. Smaller than
            ``tolerance_m`` so the foot of a bush or a trunk does not lift the surface
            (measured, forest cover IoU 0.630 / 0.639 at 0.2 / 0.1 m).
        sensor_height_m: LiDAR height above the ground under the robot, m; gives the
            sensor's z when only the robot's pose is known.
        fused_spread_m: the fused map's ground (``build_layers``): a cell whose ground
            points, over all fused scans, span more than this takes the lowest of them
            instead of their mean. Ground labels err upwards only (a canopy's underside
            taken for ground in a scan that did not see the ground under it), so the
            lowest is the one seen right. ``inf`` disables. Measured on forest seed 0
            at 40 s (Navigator): 524 of the 539 cells it changes had a mean more than
            0.3 m above the true ground.
        The slope-cone test (``cone_slope_deg``, ``dh0_m``) also runs on the fused ground
            (``cone_slope_deg`` 90 disables both): a cell lying above some fused ground cell by more than
            ``dh0_m + tan(cone_slope)·distance`` has a wrong ground (unknown in the
            fused map: its traversability comes from the cells around it). Measured
            on the same map: it flags 994 cells, every one more than 0.3 m above the
            true ground; blocked cells more than 1.5 m from any true object footprint
            1,182 → 846.
    """

    cell_m: float = 1.0
    dh0_m: float = 0.3
    max_slope_deg: float = 35.0
    cone_slope_deg: float = 20.0
    max_cell_spread_m: float = 1.0
    tolerance_m: float = 0.2
    max_below_m: float = 1.0
    max_extent_m: float = 2000.0
    margin_m: float = 5.0
    refine_tolerance_m: float = 0.1
    sensor_height_m: float = 0.6
    fused_spread_m: float = 0.3

    def __post_init__(self) -> None:
        v = self.fused_spread_m
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:  # inf allowed (off)
            raise ConfigError(f"GroundConfig.fused_spread_m must be > 0 (inf disables), got {v!r}")
        check_fields(self, cell_m=positive, dh0_m=non_negative, max_cell_spread_m=positive, tolerance_m=positive,
                     max_below_m=non_negative, max_extent_m=positive, refine_tolerance_m=positive,
                     sensor_height_m=positive,
                     margin_m=non_negative,
                     max_slope_deg=(in_range, 0.0, 80.0), cone_slope_deg=(in_range, 1.0, 90.0))
@dataclass(frozen=True)
class ClusterConfig:
    """Euclidean cluster extraction of the non-ground points.

    ``method="voxel"`` (default): sparse-voxel connected components (26
    neighbours) on an anisotropic voxel grid, a numba union-find; two points
    join when their voxels touch, i.e. a Euclidean clustering with a
    tolerance of one voxel. The taller z voxel bridges the vertical gaps
    between a spinning LiDAR's rings at range. ``method="dbscan"``: Open3D's
    ``cluster_dbscan`` after a ``voxel_xy_m`` voxel downsample (the labels are
    carried back to every point), the paper's stand-in for PCL.

    Only non-ground points between ``min_height_m`` and ``max_height_m`` above
    the local ground are clustered; the others get label ``-1`` (never cover).

    Attributes:
        method: ``"voxel"`` or ``"dbscan"``.
        voxel_xy_m, voxel_z_m: voxel edge along x/y and along z, m.
        eps_m, min_points: DBSCAN neighbourhood radius (m) and core size.
        min_height_m: lower points are low clutter (grass, curbs, and ground on
            slopes the surface estimate left a little above tolerance): they would
            bridge a trunk or a bush to the ground around it, m. They still count
            as obstacles for traversability.
        max_height_m: higher points are overhang (canopies, eaves): in a forest the
            canopies join every tree into one cluster whose bounding box is so
            large that its density fails ``d_min`` (measured: the forest's bushes
            were lost that way). They still count for the height map. ``inf``
            clusters everything (the paper).
    """

    method: str = "voxel"
    voxel_xy_m: float = 0.5
    voxel_z_m: float = 1.0
    eps_m: float = 0.6
    min_points: int = 3
    min_height_m: float = 0.3
    max_height_m: float = 3.0

    def __post_init__(self) -> None:
        if self.method not in ("voxel", "dbscan"):
            raise ConfigError(f"ClusterConfig.method must be 'voxel' or 'dbscan', got {self.method!r}")
        check_fields(self, voxel_xy_m=positive, voxel_z_m=positive, eps_m=positive, min_points=positive_int,
                     min_height_m=non_negative)
        try:
            hi = float(self.max_height_m)
        except (TypeError, ValueError):
            raise ConfigError(f"ClusterConfig.max_height_m must be a number, got {self.max_height_m!r}") from None
        if not hi > self.min_height_m:  # inf allowed, NaN rejected
            raise ConfigError(f"ClusterConfig.max_height_m must exceed min_height_m={self.min_height_m} "
                              f"(inf allowed), got {self.max_height_m!r}")


@dataclass(frozen=True)
class CoverConfig:
    """The paper's cover criteria ``h_j ≥ h_min, d_j ≥ d_min, v_j ≥ v_min`` and two guards.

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
        max_base_height_m: extension of the paper: the cluster's lowest point
            must be within this height of the local ground, so an overhanging
            canopy with no trunk under it (the robot can be seen beneath it) is
            not cover. ``inf`` disables it (the paper's literal rule).
        band_m: extension: points higher than this above the local ground do
            not enter the cover density ``c_ij`` (numerator nor denominator),
            so a cell under a canopy is not cover, and a wall cell is 1.
            ``inf`` gives the paper's literal ``c_ij`` over all points.
        push_m: when the sensor position is known (fusion), cover points count
            in the cover map ``push_m`` further along their ray (away from the
            sensor): a LiDAR return lies on the object's surface and the solid is
            behind it, so range noise does not smear a face lying on a cell
            boundary into the free cell in front of it. 0 disables it. Default
            0.15 m: half a thin wall (0.3 m), inside a 0.15 m-radius trunk;
            measured on the simulated scenes (0.08 / 0.15 / 0.25 m: urban IoU
            0.86 / 0.87 / 0.83, forest 0.48 / 0.52 / 0.53).
        column_max_radius_m: sub-cell footprints of thin round objects (trunks,
            poles): when the sensor position is known, the cover points in the
            band are split into xy-connected pieces (``column_link_m`` cells, 8
            neighbours) and a circle is fitted to each (Kåsa); a piece whose
            circle has a radius up to this, fits with an RMS radial residual of at
            most ``column_rms_m + column_rms_rel·R`` and has its centre beyond the
            points as seen from the sensor is a *column*: instead of its points,
            its disc enters the cover map, stamped into the cells at least
            ``column_min_fraction`` inside it (the most covered cell when none
            is). A LiDAR sees a trunk's near face only; the points land in every
            cell the face crosses, including cells the trunk barely touches, and
            pushing them along the ray cannot tell a 5 % sliver from a 60 %
            share. 0 disables it. Default 0.6 m: trunks (0.2–0.45 m in the scenarios),
            not bushes. Measured (cover IoU urban / forest / mixed): 0 → 0.844 / 0.543 /
            0.620 with the session-1 settings, 0.6 → 0.844 / 0.606 / 0.668; with the other
            session-2 defaults 0.6 → 0.853 / 0.635 / 0.692 and 1.6 (round bushes too)
            → 0.838 / 0.644 / 0.700 (with ``column_rms_rel`` 0.2: 0.836 / 0.658 / 0.690):
            a gain in the forest bought with box corners fitted as discs in town.
            (Forest figures in these docstrings are from before main's 584c276, which
            lowered the forest berm; after it, session-1 settings give 0.514 and the
            session-2 defaults 0.648.)
        column_link_m, column_rms_m, column_rms_rel, column_min_points,
        column_min_fraction: see ``column_max_radius_m``.
        ground_weight: each ground point of the band counts this much in the denominator: ``c_ij = |P^c| / (|P_band| − (1 −
            w)·|P_ground|)``. 0 is the session-2 rule; ground seen under an
            overhang now counts as cover (``overhang_reach_m``), so the ground
            that remains is mostly open ground beside an object, and a cell holding
            40 ground returns and 3 returns of a wall face crossing its corner is
            not cover. Measured with the other settings of the time, feet on
            (IoU / false cover, forest; mixed IoU;
            urban IoU): 0 → 0.706 / 2.24 %, 0.733, 0.851; 0.1 → 0.707 /
            1.99 %, 0.735, 0.849; 0.3 → 0.707 / 1.73 %, 0.731, 0.851; 0.5 → 0.700 /
            1.61 %, 0.734; 1 (the paper's ratio) → 0.675 / 1.44 %, 0.726, 0.859.
        overhang_reach_m: when the sensor position is known (fusion), a ground
            return whose ray passed *under* a cover point of the same firing column
            (an ``overhang_az_deg`` azimuth bin; the cover point nearer by
            ``overhang_min_gap_m`` to this reach and above the ray, and no cover
            point of that span below the ray) lies under the object's overhang,
            inside its footprint (the ground under a bush's bulge, which the widest
            disk of the bush covers): it stays ground and counts as a cover point
            in the cover map. 0 disables it. Measured on the simulated routes:
            97 % of the flagged returns lie inside a true footprint; reach 1.5 /
            0.8 / 0.5 m → forest IoU 0.696 / 0.714 / 0.703 with false cover 3.09 /
            2.39 / 2.00 % (``ground_weight`` 0, feet as cover), mixed 0.745 / 0.737
            / 0.723; the flagged returns outside a footprint lie 0.7–1.5 m beyond
            the nearest cover point of their column (rays grazing a bush's rim),
            those inside 0.2–0.8 m.
        overhang_max_range_m: ground returns farther from the sensor are not tested
            (measured: 90 % of the flagged returns inside a footprint lie within
            9.4 m, while those outside reach 22 m; the cap keeps the test's cost in
            ``perception_ms`` under 1 ms).
        overhang_az_deg, overhang_min_gap_m: see ``overhang_reach_m`` (the VLP-32C
            fires every 0.2°; a return's azimuth is taken about the robot's position).
        round_max_radius_m: shape completion of round cover objects (bushes, shrubs,
            drums) when the sensor position is known (fusion). A LiDAR sees an object's
            near face only, so the cells of its far half and the ground under its bulge
            read open or unknown. Per cover cluster, the band returns are binned by
            azimuth about the sensor (``round_az_deg``) and the nearest return in xy of
            each bin kept: for a convex object these lie on the near part of its footprint's
            outline (a bush's widest disk, whichever ring hit it). The run of bins is split at
            more than ``round_gap_bins`` empty bins, at range jumps above ``round_jump_m``
            (depth edges) and at interior range maxima (``round_kink_m`` hysteresis: a convex
            outline has a single range minimum, a maximum between two minima is where two
            objects meet), and a circle is fitted to each piece of at least
            ``round_min_points`` bins (Kåsa). *Assumption*: a piece whose points fit a circle
            well is the near arc of a round object, whose footprint is the full disc. It is
            accepted only when the radius lies in ``[round_min_radius_m, round_max_radius_m]``,
            the RMS radial residual is at most ``round_rms_m + round_rms_rel·R`` (a box corner
            seen diagonally fits a circle with an RMS of ~0.1·R: rejected), the centre lies
            beyond the points, the arc spans at least ``round_min_arc_deg`` about the centre,
            its sagitta is at least ``round_min_sag_rms`` RMS (a wall face, a line, never
            bows out of its chord), at most ``round_cut_frac`` of its bins are *cut* (the
            cluster goes on above the band no farther than ``round_jump_m`` beyond the
            outline while the band's returns reach its top: the outline may be the band's
            cut through a canopy), and fewer than ``round_beneath_max`` returns lie within
            ``round_inner_frac·R`` of the centre more than ``round_beneath_m`` below the
            object's lowest return (ground seen beneath the middle: an overhang, not a solid
            standing there). Then every cell at least ``column_min_fraction`` inside the disc
            gets ``round_weight × (the piece's band points / disc cells)`` cover points
            (at least 1), and that scan's ground returns there count as cover points. 0
            disables it; 2.5 m (default since session 6) suits the simulated worlds (bushes
            0.6–1.8 m). Session 6: on by default with the four settings below
            (``h_top_base_max_m`` 0.4, ``cell_base_max_m`` 2.5, ``facade_link_m`` 2.0,
            ``TraversabilityConfig.completion_blocks`` False): the session-5 closed-loop
            losses with them came from the navigation pose (a yaw ramp between ICP keyframes
            from a raw-odometry yaw-scale error that smeared the fused map, and a 2.5 m
            position error at the goal), not from the settings; with the nav pose on
            calibrated odometry they hold (see README, "Perception"). History: off by default for the closed loop until session 6: with it (2.5 m) the Navigator's forest runs
            (full episodes, seeds 0 / 2 / 3) all ran out of the 200 s (248 / 244 / 202 m
            driven, unexposed) where without it seeds 0 and 2 reached the goal in 120 / 144 s
            (seed 1 reached it both ways, 135 / 125 s): completed bush discs are cover, and
            cover cells are blocked (``TraversabilityConfig.cover_blocks``), which narrows the
            corridors along the bush belts. Not yet understood which part matters.
            Session 5, on main 4561f81 (the Navigator changed since): with 2.5 m alone the forest
            seeds 0 and 2 both reach the goal (115.4 s / 146.0 m, 110.7 s / 139.5 m), so that
            failure no longer reproduces.
            Measured (``python -m encomp.evaluation.perception``, seed 0; IoU / false cover,
            off → on): urban 0.849 / 0.28 % → 0.851 / 0.28 %, forest 0.693 / 1.65 % → 0.774 /
            1.66 %, mixed 0.731 / 0.48 % → 0.780 / 0.48 %; on generated worlds
            (``encomp.sim.generate``, straight start→goal route, 8 scans) forest-1 0.445 /
            5.10 % → 0.480 / 5.46 %, forest-3 0.501 / 1.50 % → 0.550 / 1.54 %, mixed-2 0.398 /
            2.80 % → 0.414 / 2.88 %, urban-4 0.820 / 1.24 % → 0.823 / 1.24 % (the false cover
            it adds there: canopies over a wrongly high ground that pass every test). Cost:
            about +0.3 ms in ``perception_ms`` (the bench's surface-sampled cloud, paired runs
            under load; 0.6 ms before the polynomial atan2). Earlier
            variants (before the cut and beneath tests, forest / mixed IoU): without the kink
            split 0.756 / 0.752, with 0.2° bins (one firing per bin) 0.723 / 0.776. The fits
            on the forest route: 63 bushes and 1 canopy, centre error median 0.05 m (90th
            percentile 0.20 m), radius median 0.055 m short (a ring rarely hits the widest
            level exactly; the simulator's ellipsoids are 20-gons).
        round_min_radius_m, round_az_deg, round_gap_bins, round_jump_m, round_kink_m,
        round_min_points, round_rms_m, round_rms_rel, round_min_arc_deg, round_min_sag_rms,
        round_weight, round_cut_frac, round_inner_frac, round_beneath_m, round_beneath_max:
            see ``round_max_radius_m``.
        h_top_base_max_m: extension (default 0.4 m since session 6; 0 = off): a cluster whose lowest point lies at most
            this above the local ground also passes the height test when its *top* lies at least
            ``h_min_m`` above the ground (``base + h_j ≥ h_min``): a bush seen over another, or
            whose foot the ground segmentation took, shows only its rings above
            ``ClusterConfig.min_height_m`` (measured on the forest route: fragments 0.33–0.8 m
            above ground of bushes 1.2–1.7 m tall, ``h_j`` 0.4–0.48 m). Rocks (open ground in
            the evaluation) 0.5–0.8 m tall pass it too. Measured with round completion, the facade
            links and ``cell_base_max_m`` 2.5 on (IoU / false cover): forest 0.816 / 0.94 % →
            0.826 / 1.07 % at 0.4 m (0.829 / 1.08 % at 0.6 m), mixed 0.824 → 0.828, urban unchanged.
        cell_base_max_m: extension for fused maps (default 2.5 m since session 6; ``inf`` = off), when the layers are
            built: a cell whose lowest cover return (``CellStats.zcov_min``) lies more than this
            above the lowest fused ground (``GroundConfig.fused_spread_m``, ``cone_slope_deg``) within
            ``cell_base_radius_m`` of it is not cover (its cover count is taken as 0). Why: a
            canopy seen from 30–90 m over a wrongly high ground estimate of that scan (the ground
            under it was hidden) passes ``max_base_height_m`` against that scan's ground. Measured
            on the forest route: 86 of the 87 false cover cells more than a cell from any cover
            object lay under canopies, their returns 2.7–4.8 m above the true ground; the fused
            ground of all scans (nearer ones saw the ground there) is right to 0.03 m around them.
            A per-cluster test against the fused ground of the *earlier* scans only removed 4–17
            of them (that ground was still unknown or just as wrong). 2.5 m: canopy bases in the
            scenarios are 2.2 m and more above the ground; 1.0 / 1.5 m also removed bush cells
            (forest IoU 0.72 / 0.79 against 0.806 at 2.0 m and 0.808 at 2.5 m, with completion
            and the facade links on).
        cell_base_radius_m: see ``cell_base_max_m``.
        facade_link_m: extension (default 2.0 m since session 6; 0 = off): a facade seen at a grazing angle from
            afar falls apart into single vertical columns of returns, 1–1.5 m apart along the
            face, each cluster too thin for ``v_min_m3``. Clusters that fail only the volume
            test (tall enough, enough points, low base) and whose xy centres lie within this of
            each other are linked; a linked group of at least ``facade_min_columns`` columns whose
            centres lie on a line (RMS distance at most ``facade_line_rms_m``) is cover.
            Measured on the mixed route: 38 such clusters along two building faces in the first
            scan (7 returns each, ``v_j`` ≤ 0.003 m³); 2.0 m, with round completion on: mixed IoU
            0.780 → 0.815, urban 0.851 → 0.881, forest unchanged, false cover 0.48 → 0.51 % (mixed).
            (1.6 m: 0.814 / 0.879.)
        facade_min_columns, facade_line_rms_m: see ``facade_link_m``.
    """

    h_min_m: float = 0.5
    d_min_per_m3: float = 0.5
    v_min_m3: float = 0.03
    min_points: int = 3
    max_base_height_m: float = 1.0
    band_m: float = 2.0
    push_m: float = 0.15
    column_max_radius_m: float = 0.6
    column_link_m: float = 0.25
    column_rms_m: float = 0.03
    column_rms_rel: float = 0.1
    column_min_points: int = 8
    column_min_fraction: float = 0.25
    ground_weight: float = 0.3
    overhang_reach_m: float = 0.8
    overhang_az_deg: float = 0.2
    overhang_min_gap_m: float = 0.1
    overhang_max_range_m: float = 30.0
    round_max_radius_m: float = 2.5
    round_min_radius_m: float = 0.3
    round_az_deg: float = 0.4
    round_gap_bins: int = 2
    round_jump_m: float = 0.3
    round_kink_m: float = 0.05
    round_min_points: int = 13
    round_rms_m: float = 0.03
    round_rms_rel: float = 0.02
    round_min_arc_deg: float = 60.0
    round_min_sag_rms: float = 3.0
    round_weight: float = 1.0
    round_cut_frac: float = 0.25
    round_inner_frac: float = 0.5
    round_beneath_m: float = 0.6
    round_beneath_max: int = 3
    h_top_base_max_m: float = 0.4
    cell_base_max_m: float = 2.5
    cell_base_radius_m: float = 1.5
    facade_link_m: float = 2.0
    facade_min_columns: int = 3
    facade_line_rms_m: float = 0.1

    def __post_init__(self) -> None:
        check_fields(self, round_max_radius_m=non_negative, round_min_radius_m=non_negative,
                     round_az_deg=(in_range, 1e-3, 10.0), round_jump_m=positive,
                     round_min_points=positive_int, round_rms_m=non_negative, round_rms_rel=non_negative,
                     round_min_arc_deg=(in_range, 0.0, 360.0), round_min_sag_rms=non_negative, round_kink_m=positive,
                     round_inner_frac=(in_range, 0.0, 1.0), round_cut_frac=(in_range, 0.0, 1.0), round_beneath_m=non_negative, round_beneath_max=positive_int,
                     round_weight=positive)
        g = self.round_gap_bins
        if isinstance(g, bool) or not isinstance(g, int) or g < 0:
            raise ConfigError(f"CoverConfig.round_gap_bins must be an int >= 0, got {g!r}")
        if self.round_min_points < 3:
            raise ConfigError(f"CoverConfig.round_min_points must be >= 3 (a circle needs three points), "
                              f"got {self.round_min_points!r}")
        check_fields(self, overhang_reach_m=non_negative, overhang_az_deg=(in_range, 1e-3, 10.0),
                     overhang_min_gap_m=non_negative, overhang_max_range_m=positive,
                     ground_weight=(in_range, 0.0, 1.0), h_min_m=non_negative, d_min_per_m3=non_negative, v_min_m3=non_negative,
                     min_points=positive_int, push_m=non_negative, column_max_radius_m=non_negative,
                     column_link_m=positive, column_rms_m=non_negative, column_rms_rel=non_negative,
                     column_min_points=positive_int, column_min_fraction=(in_range, 1e-6, 1.0))
        check_fields(self, h_top_base_max_m=non_negative, cell_base_radius_m=non_negative, facade_link_m=non_negative,
                     facade_min_columns=positive_int, facade_line_rms_m=non_negative)
        for name in ("max_base_height_m", "band_m", "cell_base_max_m"):
            v = getattr(self, name)
            try:
                f = float(v)
            except (TypeError, ValueError):
                raise ConfigError(f"CoverConfig.{name} must be a number, got {v!r}") from None
            if not f > 0:  # inf allowed, NaN rejected
                raise ConfigError(f"CoverConfig.{name} must be > 0 (inf allowed), got {v!r}")


@dataclass(frozen=True)
class TraversabilityConfig:
    """Height-step and slope test at the robot's radius (Jackal-class defaults).

    A cell is blocked when a non-ground point between ``step_max_m`` and
    ``robot_height_m + clearance_m`` above the local ground falls in it (an
    obstacle the body would hit; canopy above that is ignored) or when the
    ground slope measured across the robot's diameter exceeds
    ``max_slope_deg``. Blocked cells are inflated by ``robot_radius_m``.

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
            on the forest route (lowered berm): traversable cells inside a solid 3.7 → 2.4 %,
            falsely blocked free cells 3.39 → 4.48 % (false cover cells, inflated). Only in
            :func:`~encomp.perception.layers.build_layers` (the cover map is needed).
        (In the fused map, a cell's body-height obstacle counts only
            when its lowest obstacle return (``CellStats.zobs_min``) lies at most
            ``robot_height_m + clearance_m`` above the fused ground
            (``GroundConfig.fused_spread_m``, ``cone_slope_deg``). An obstacle's height is
            measured per scan against that scan's ground; where a scan took a canopy's
            underside for ground, the canopy a metre above read as a body-height
            obstacle. Measured on forest seed 0 at 40 s: phantom blocked cells 846 → 737.)
        completion_blocks: with ``cover_blocks``, whether the cover points added by round-object
            completion (``CoverConfig.round_max_radius_m``: the disc stamped over the unseen far
            half of a bush) count in the blocking test. ``False`` (default since session 6): a cell is blocked by
            the cover of its returns only (as without completion), so the completed discs are
            cover in the cover layer but do not narrow corridors; the disc's far half is still
            blocked where a return (an obstacle, or cover returns) says so. Measured on the
            routes (``python -m encomp.evaluation.perception_diag``): the cover layer is the same;
            traversable cells inside true solids rise back to the level without completion
            (forest 1.54 → 1.83 %, mixed 1.62 → 1.92 %, with the other defaults), truly free cells
            falsely blocked do not change (forest 2.76 %, mixed 0.32 %): the completed discs lie
            inside the true bushes. Whether it fixes the closed-loop failures that keep completion
            off (see ``CoverConfig.round_max_radius_m``) is not measured yet.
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
