"""Fusion of successive scans into a world-frame rolling map, and robot-centric crops."""
from __future__ import annotations

import math

import numpy as np

from encomp._validate import as_float_array, finite_scalar
from encomp.errors import GridError, InputError
from encomp.geometry import Pose2
from encomp.grid import GridSpec
from encomp.maps import MultiMap
from encomp.perception.config import PerceptionConfig
from encomp.perception.ground import GROUND_MARGIN_M
from encomp.perception.layers import CellStats, build_layers
from encomp.perception.pipeline import process_scan, scan_stats
from encomp.perception.scan import ScanResult

__all__ = ["FusedMap", "crop_layer", "robot_crop", "critic_stack", "CRITIC_LAYERS", "MAX_WINDOW_CELLS"]

#: Most cells per side of a :class:`FusedMap` window (4096² cells hold about 2 GB of cell
#: statistics): a bound against sizes that cannot be allocated, not a recommendation.
MAX_WINDOW_CELLS = 4096

#: Default critic channels (the paper's ``s = [C, T, H, M_g, ...]`` perception part).
CRITIC_LAYERS = ("cover", "height", "traversable", "goal_dist", "goal_angle")


class FusedMap:
    """World-frame map fused over scans, on a rolling window around the robot.

    The window is a fixed ``size_m`` square of ``resolution_m`` cells. When the
    robot gets farther than ``recenter_m`` from the window centre, the window is
    moved by a whole number of cells so that the robot is at its centre again;
    cells that leave it are forgotten (bounded memory), cells that enter are
    unobserved. Heights are world z, so fused scans must be in the world frame.

    Args:
        size_m: window edge, m.
        resolution_m: cell size, m; ``size_m / resolution_m`` is at most
            :data:`MAX_WINDOW_CELLS`.
        config: perception settings.
        recenter_m: distance from the centre that triggers a shift (default size/4).
        center_xy_m: initial window centre, m.
        ground_prior: give each new raw scan the fused ground seen so far as a
            prior for its ground segmentation (see ``segment_ground``). Then the
            order of scans matters; with ``False`` fusing scans equals
            processing their union.
    """

    def __init__(self, size_m: float = 100.0, resolution_m: float = 0.5,
                 config: PerceptionConfig = PerceptionConfig(), recenter_m: float | None = None,
                 center_xy_m=(0.0, 0.0), ground_prior: bool = True) -> None:
        for name, v in (("size_m", size_m), ("resolution_m", resolution_m)):
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a positive finite number, got {v!r}")
        if not isinstance(config, PerceptionConfig):
            raise InputError(f"config must be a PerceptionConfig, got {type(config).__name__}")
        c = as_float_array("center_xy_m", center_xy_m).ravel()
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise InputError(f"center_xy_m must be two finite numbers (m), got {center_xy_m!r}")
        self.config = config
        self.resolution_m = float(resolution_m)
        cells = size_m / resolution_m
        if cells > MAX_WINDOW_CELLS:
            raise InputError(f"size_m={size_m!r} at resolution_m={resolution_m!r} is {cells:.4g} cells per side, "
                             f"more than MAX_WINDOW_CELLS={MAX_WINDOW_CELLS}")
        self.n = int(round(cells))
        if self.n < 1:
            raise InputError(f"size_m={size_m!r} is smaller than one cell of {resolution_m!r} m")
        self.recenter_m = float(size_m) / 4 if recenter_m is None else float(recenter_m)
        self.ground_prior = bool(ground_prior)
        self.stats = CellStats.empty(self._grid_at((float(c[0]), float(c[1]))))
        self.n_scans = 0

    @property
    def grid(self) -> GridSpec:
        return self.stats.grid

    def _grid_at(self, center_xy_m) -> GridSpec:
        d = self.resolution_m
        half = 0.5 * self.n * d
        # Snap the origin to whole cells so shifted windows stay aligned.
        try:
            x0 = math.floor((center_xy_m[0] - half) / d + 0.5) * d
            y0 = math.floor((center_xy_m[1] - half) / d + 0.5) * d
            return GridSpec(x0, y0, d, (self.n, self.n))
        except (OverflowError, GridError):  # |x| near the float range: no cell of d m there
            raise InputError(f"window centre ({center_xy_m[0]:.6g}, {center_xy_m[1]:.6g}) m (center_xy_m or the "
                             f"pose) is too far from the origin to place {d} m cells") from None

    def _recenter(self, xy) -> None:
        g = self.grid
        cx = g.x_min_m + 0.5 * self.n * g.resolution_m
        cy = g.y_min_m + 0.5 * self.n * g.resolution_m
        if max(abs(xy[0] - cx), abs(xy[1] - cy)) <= self.recenter_m:
            return
        new = self._grid_at(xy)
        di = int(round((new.x_min_m - g.x_min_m) / g.resolution_m))
        dj = int(round((new.y_min_m - g.y_min_m) / g.resolution_m))
        fresh = CellStats.empty(new)
        fresh.n_outside = self.stats.n_outside
        n = self.n
        si0, si1 = max(di, 0), min(n + di, n)  # source rows kept
        sj0, sj1 = max(dj, 0), min(n + dj, n)
        if si0 < si1 and sj0 < sj1:
            for name, a in self.stats.arrays().items():
                getattr(fresh, name)[si0 - di:si1 - di, sj0 - dj:sj1 - dj] = a[si0:si1, sj0:sj1]
        self.stats = fresh

    def update(self, scan, pose: Pose2, origin_m=None) -> ScanResult:
        """Fuse one scan: ``scan`` is an ``(N, 3)`` world-frame cloud (m) or a :class:`ScanResult`
        taken with the sensor above ``pose`` (its position orients the cover push,
        :data:`~encomp.perception.pipeline.COVER_PUSH_M`, and the fitted discs).

        The window is recentred on ``pose`` first; points beyond the window (plus
        :data:`~encomp.perception.ground.GROUND_MARGIN_M`) are dropped before processing. An
        empty or all-invalid scan leaves the map unchanged (and is still counted in ``n_scans``).

        ``origin_m``: the sensor's world position ``(x, y, z)`` when known; otherwise
        it is taken above ``pose`` at ``config.ground.sensor_height_m`` over the ground
        there (the fused ground, else the scan's lowest returns near the robot). It
        drives the ground seen under cover objects and the ``top_unseen`` layer.

        Raises:
            InputError: ``pose`` is not a :class:`~encomp.geometry.Pose2`, or the cloud is not
                ``(N, 3)`` numeric, or ``origin_m`` is not three finite numbers.
        """
        if not isinstance(pose, Pose2):
            raise InputError(f"pose must be a Pose2, got {type(pose).__name__}")
        self._recenter((pose.x_m, pose.y_m))
        if isinstance(scan, ScanResult):
            res = scan
        else:
            g, m = self.grid, GROUND_MARGIN_M
            prior = None
            if self.ground_prior and self.n_scans > 0:
                prior = (g, self.stats.g_sum, self.stats.g_n)
            if origin_m is None:
                origin_m = self._sensor_origin(scan, pose)
            res = process_scan(scan, self.config, (g.x_min_m - m, g.y_min_m - m, g.x_max_m + m, g.y_max_m + m),
                               ground_prior=prior, origin_m=origin_m)
            self.stats.n_outside += res.n_cropped
        if len(res.points):
            oz = None
            if origin_m is not None:
                oz = float(np.asarray(origin_m, dtype=np.float64).ravel()[2])
            scan_stats(res, self.grid, self.config, into=self.stats, origin_xy_m=(pose.x_m, pose.y_m), origin_z_m=oz)
        self.n_scans += 1
        return res

    def _sensor_origin(self, scan, pose: Pose2):
        """Sensor position over ``pose``: fused ground within 1.5 m, else the 10th
        percentile z of the finite returns within 3 m, plus the sensor height; None
        when neither exists."""
        x, y = pose.x_m, pose.y_m
        g = self.grid
        d = g.resolution_m
        ij = g.world_to_cell(np.array([x, y]))
        k = int(math.ceil(1.5 / d))
        i0, i1 = max(int(ij[0]) - k, 0), min(int(ij[0]) + k + 1, g.nx)
        j0, j1 = max(int(ij[1]) - k, 0), min(int(ij[1]) + k + 1, g.ny)
        z = None
        if i0 < i1 and j0 < j1:
            n = self.stats.g_n[i0:i1, j0:j1]
            if n.sum() > 0:
                z = float(self.stats.g_sum[i0:i1, j0:j1].sum() / n.sum())
        if z is None:
            a = as_float_array("scan", scan)
            if a.ndim != 2 or a.shape[1] != 3 or len(a) == 0:
                return None
            near = (np.abs(a[:, 0] - x) <= 3.0) & (np.abs(a[:, 1] - y) <= 3.0) & np.isfinite(a[:, 2])
            if not near.any():
                return None
            z = float(np.quantile(a[near, 2], 0.1))
        return (x, y, z + self.config.ground.sensor_height_m)

    def to_multimap(self, goal_xy_m=None) -> MultiMap:
        """The fused layers (see :func:`~encomp.perception.layers.build_layers`)."""
        return build_layers(self.stats, self.config, goal_xy_m)


def crop_layer(layer: np.ndarray, grid: GridSpec, pose: Pose2, shape: tuple[int, int],
               resolution_m: float | None = None, fill: float = np.nan) -> np.ndarray:
    """Robot-centric crop of a world layer, rotated into the robot's heading.

    Crop cell ``[u, v]`` has its centre at robot-frame ``(x_u, y_v)`` with
    ``x_u = (u − (H−1)/2)·δ`` forward and ``y_v = (v − (W−1)/2)·δ`` left; its value
    is the world cell under ``pose ⊕ (x_u, y_v)`` (nearest cell), ``fill`` off the map.
    """
    try:
        H, W = (int(v) for v in shape)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"shape must be two positive ints (H, W), got {shape!r}") from None
    if not (1 <= H <= MAX_WINDOW_CELLS and 1 <= W <= MAX_WINDOW_CELLS):
        raise InputError(f"shape must be two ints in [1, MAX_WINDOW_CELLS={MAX_WINDOW_CELLS}], got {shape!r}")
    if not isinstance(pose, Pose2):
        raise InputError(f"pose must be a Pose2, got {type(pose).__name__}")
    d = grid.resolution_m if resolution_m is None else finite_scalar("resolution_m", resolution_m)
    if not d > 0:
        raise InputError(f"resolution_m must be a positive finite number, got {resolution_m!r}")
    xu = (np.arange(H) - 0.5 * (H - 1)) * d
    yv = (np.arange(W) - 0.5 * (W - 1)) * d
    XU, YV = np.meshgrid(xu, yv, indexing="ij")
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    # Round the rotation of exact right angles so 90° crops are exact permutations.
    c = round(c) if abs(c - round(c)) < 1e-12 else c
    s = round(s) if abs(s - round(s)) < 1e-12 else s
    wx = pose.x_m + c * XU - s * YV
    wy = pose.y_m + s * XU + c * YV
    ij = grid.world_to_cell(np.stack([wx, wy], axis=-1))
    ok = grid.in_bounds(ij)
    out = np.full((H, W), fill, dtype=np.float64)
    out[ok] = np.asarray(layer)[ij[ok][:, 0], ij[ok][:, 1]]
    return out


def robot_crop(mm: MultiMap, pose: Pose2, shape: tuple[int, int] = (64, 64),
               resolution_m: float | None = None, names=None) -> MultiMap:
    """Robot-centric crops of ``mm``'s layers as a MultiMap on a ``robot``-frame grid.

    Raises:
        InputError: a layer of ``names`` that ``mm`` lacks, a ``shape`` that is not two ints in
            ``[1, MAX_WINDOW_CELLS]``, a ``resolution_m`` that is not positive and finite.
    """
    if not isinstance(mm, MultiMap):
        raise InputError(f"mm must be a MultiMap, got {type(mm).__name__}")
    names = list(mm.layers) if names is None else list(names)
    missing = [n for n in names if n not in mm]
    if missing:
        raise InputError(f"names: the map has no layer(s) {missing} (has: {sorted(mm.layers)})")
    d = mm.grid.resolution_m if resolution_m is None else finite_scalar("resolution_m", resolution_m)
    if not d > 0:
        raise InputError(f"resolution_m must be a positive finite number, got {resolution_m!r}")
    try:
        H, W = (int(v) for v in shape)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"shape must be two positive ints (H, W), got {shape!r}") from None
    g = GridSpec(-0.5 * H * d, -0.5 * W * d, d, (H, W), frame_id="robot")
    return MultiMap(g, {n: crop_layer(mm[n], mm.grid, pose, shape, d) for n in names})


def critic_stack(mm: MultiMap, pose: Pose2, names=CRITIC_LAYERS, shape: tuple[int, int] = (64, 64),
                 resolution_m: float | None = None, nan_value: float = 0.0,
                 with_known: bool = True) -> np.ndarray:
    """``(C, H, W)`` float32 robot-centric stack for the critic.

    Channels are ``names`` in order, NaN (unobserved / off map) replaced by
    ``nan_value``; with ``with_known`` one last channel is 1 where the first
    layer was observed and 0 where it was NaN, so the fill is never silent.
    Height is made relative to the ground under the robot when known.
    Raises the errors of :func:`robot_crop`.
    """
    crops = robot_crop(mm, pose, shape, resolution_m, names)
    chans = []
    for n in names:
        a = crops[n]
        if n == "height":
            ref = mm.sample("ground", np.array([pose.x_m, pose.y_m])) if "ground" in mm else np.nan
            if np.isfinite(ref):
                a = a - float(ref)
        chans.append(a)
    if with_known:
        chans.append(np.isfinite(crops[names[0]]).astype(np.float64))
    out = np.stack(chans).astype(np.float32)
    return np.nan_to_num(out, nan=nan_value, posinf=nan_value, neginf=nan_value)
