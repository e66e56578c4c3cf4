"""Grid specification and world <-> cell conversion (core layer).

Convention (written down once, used everywhere)
-----------------------------------------------
The paper projects a point to a cell by ``i = floor((x - x_min) / δ)`` and
``j = floor((y - y_min) / δ)``. encomp-nav keeps that literally:

* array axis 0 is ``i`` and runs along world **x** (east),
* array axis 1 is ``j`` and runs along world **y** (north),

so a layer of a grid with ``shape == (nx, ny)`` is indexed ``layer[i, j]``.
To show a layer as an image with north up use ``layer.T`` with
``origin="lower"`` (the plotting module does this).

Cells are half-open: cell ``i`` covers ``[x_min + i·δ, x_min + (i+1)·δ)``.
A point exactly on an inner boundary belongs to the higher cell; a point on
the upper outer edge ``x_min + nx·δ`` is outside. Because ``0.3 / 0.1`` is
``2.999…`` in floating point, coordinates within ``1e-9`` cells *below* a
boundary are snapped onto it before the floor, so points that are on a
boundary in decimal arithmetic land where a reader expects.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from encomp.errors import GridError

__all__ = ["GridSpec", "SNAP_CELLS", "RESOLUTION_RANGE_M", "MAX_CELLS"]

#: Tolerance (in cells) used to snap coordinates onto cell boundaries.
SNAP_CELLS = 1e-9

#: Range of ``GridSpec.resolution_m``, m: finer or coarser cells map no robot's world, and
#: quantities derived from them (cell areas, radii in cells) overflow.
RESOLUTION_RANGE_M = (1e-6, 1e6)

#: Most cells of one grid (8192²; a float64 layer of it is 512 MiB): every layer is
#: allocated at the grid's shape, so a bigger grid is an error, not an allocation.
MAX_CELLS = 8192 * 8192


def _number(name: str, v, positive: bool = False) -> float:
    """``v`` as a finite float (> 0 with ``positive``), else a :class:`GridError` naming ``name``."""
    try:
        f = float(v) if not isinstance(v, (bool, str, bytes)) and np.ndim(v) == 0 else math.nan
    except (TypeError, ValueError):
        f = math.nan
    if not math.isfinite(f) or (positive and f <= 0):
        raise GridError(f"{name} must be a {'positive ' if positive else ''}finite number, got {v!r}")
    return f


@dataclass(frozen=True)
class GridSpec:
    """A frozen 2-D grid in a named frame.

    Attributes:
        x_min_m, y_min_m: world coordinates of the lower-left corner of cell (0, 0), m.
        resolution_m: cell edge length δ, m, in :data:`RESOLUTION_RANGE_M`.
        shape: ``(nx, ny)``: number of cells along x (axis 0) and y (axis 1), at most
            :data:`MAX_CELLS` in all.
        frame_id: name of the frame the grid lives in (``"world"`` or ``"robot"``).
    """

    x_min_m: float
    y_min_m: float
    resolution_m: float
    shape: tuple[int, int]
    frame_id: str = "world"

    def __post_init__(self) -> None:
        for name in ("x_min_m", "y_min_m", "resolution_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise GridError(f"GridSpec.{name} must be a number, got {v!r}")
            if not math.isfinite(float(v)):
                raise GridError(f"GridSpec.{name} must be finite, got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.resolution_m <= 0:
            raise GridError(f"GridSpec.resolution_m must be > 0, got {self.resolution_m!r}")
        lo, hi = RESOLUTION_RANGE_M
        if not lo <= self.resolution_m <= hi:
            raise GridError(f"GridSpec.resolution_m must be in [{lo:g}, {hi:g}] m, got {self.resolution_m!r}")
        shape = self.shape
        if (
            not isinstance(shape, (tuple, list))
            or len(shape) != 2
            or any(isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n <= 0 for n in shape)
        ):
            raise GridError(f"GridSpec.shape must be two positive ints (nx, ny), got {shape!r}")
        object.__setattr__(self, "shape", (int(shape[0]), int(shape[1])))
        if self.shape[0] * self.shape[1] > MAX_CELLS:
            raise GridError(f"GridSpec.shape {self.shape} has more than MAX_CELLS={MAX_CELLS} cells")
        if not isinstance(self.frame_id, str) or not self.frame_id:
            raise GridError(f"GridSpec.frame_id must be a non-empty string, got {self.frame_id!r}")

    # -- construction -------------------------------------------------------------
    @classmethod
    def from_bounds(
        cls,
        x_min_m: float,
        y_min_m: float,
        x_max_m: float,
        y_max_m: float,
        resolution_m: float,
        frame_id: str = "world",
    ) -> "GridSpec":
        """Smallest grid with origin ``(x_min_m, y_min_m)`` that covers the bounds."""
        for name, v in (("x_min_m", x_min_m), ("y_min_m", y_min_m), ("x_max_m", x_max_m), ("y_max_m", y_max_m)):
            _number(name, v)
        if not (x_max_m > x_min_m and y_max_m > y_min_m):
            raise GridError(
                f"bounds must satisfy x_max > x_min and y_max > y_min, got "
                f"({x_min_m}, {y_min_m}, {x_max_m}, {y_max_m})"
            )
        if not resolution_m > 0:
            raise GridError(f"resolution_m must be > 0, got {resolution_m!r}")
        fx = (x_max_m - x_min_m) / resolution_m - SNAP_CELLS
        fy = (y_max_m - y_min_m) / resolution_m - SNAP_CELLS
        if not (math.isfinite(fx) and math.isfinite(fy)):
            raise GridError(f"bounds ({x_min_m}, {y_min_m}, {x_max_m}, {y_max_m}) at resolution_m={resolution_m!r} "
                            "give an infinite number of cells")
        nx = int(math.ceil(fx))
        ny = int(math.ceil(fy))
        return cls(x_min_m, y_min_m, resolution_m, (max(nx, 1), max(ny, 1)), frame_id)

    @classmethod
    def centered(cls, center_xy_m: tuple[float, float], size_m: float, resolution_m: float,
                 frame_id: str = "world") -> "GridSpec":
        """Square grid of ``size_m`` edge centred on ``center_xy_m`` (``size_m / resolution_m``
        rounded to whole cells).

        Raises:
            GridError: a size or resolution that is not a positive finite number, a
                centre that is not two finite numbers, or a size under half a cell.
        """
        _number("size_m", size_m, positive=True)
        _number("resolution_m", resolution_m, positive=True)
        try:
            c = np.asarray(center_xy_m, dtype=np.float64).ravel()
        except (TypeError, ValueError):
            c = np.zeros(0)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise GridError(f"center_xy_m must be two finite numbers, got {center_xy_m!r}")
        f = size_m / resolution_m
        if not math.isfinite(f):
            raise GridError(f"size_m={size_m!r} at resolution_m={resolution_m!r} gives an infinite number of cells")
        n = int(round(f))
        half = 0.5 * n * resolution_m
        return cls(center_xy_m[0] - half, center_xy_m[1] - half, resolution_m, (n, n), frame_id)

    # -- derived --------------------------------------------------------------------
    @property
    def nx(self) -> int:
        return self.shape[0]

    @property
    def ny(self) -> int:
        return self.shape[1]

    @property
    def x_max_m(self) -> float:
        return self.x_min_m + self.nx * self.resolution_m

    @property
    def y_max_m(self) -> float:
        return self.y_min_m + self.ny * self.resolution_m

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)``, as matplotlib's ``extent`` wants it."""
        return (self.x_min_m, self.x_max_m, self.y_min_m, self.y_max_m)

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny

    # -- conversions ----------------------------------------------------------------
    def world_to_cell(self, xy_m: np.ndarray) -> np.ndarray:
        """Cell indices of world points (the paper's projection rule).

        Args:
            xy_m: ``(..., 2)`` world x, y in m (extra trailing columns such as z are ignored).
        Returns:
            ``(..., 2)`` int64 ``(i, j)``; points outside the grid get indices
            outside ``[0, nx) × [0, ny)`` (use :meth:`contains` or :meth:`in_bounds`).
        """
        try:
            xy = np.asarray(xy_m, dtype=np.float64)
        except (TypeError, ValueError):
            raise GridError(f"xy_m must be numeric with shape (..., 2), got {type(xy_m).__name__}") from None
        if xy.ndim == 0 or xy.shape[-1] < 2:
            raise GridError(f"xy_m must have shape (..., 2), got {xy.shape}")
        q = np.empty(xy.shape[:-1] + (2,), dtype=np.float64)
        q[..., 0] = (xy[..., 0] - self.x_min_m) / self.resolution_m
        q[..., 1] = (xy[..., 1] - self.y_min_m) / self.resolution_m
        with np.errstate(invalid="ignore"):
            idx = np.floor(q + SNAP_CELLS)
        idx = np.where(np.isfinite(idx), idx, np.iinfo(np.int64).min // 2)
        return idx.astype(np.int64)

    def in_bounds(self, ij: np.ndarray) -> np.ndarray:
        """Boolean mask ``(...)``: which cell indices ``(..., 2)`` lie on the grid."""
        ij = np.asarray(ij)
        return (ij[..., 0] >= 0) & (ij[..., 0] < self.nx) & (ij[..., 1] >= 0) & (ij[..., 1] < self.ny)

    def contains(self, xy_m: np.ndarray) -> np.ndarray:
        """Boolean mask: which world points ``(..., 2)`` fall inside the grid."""
        return self.in_bounds(self.world_to_cell(xy_m))

    def cell_to_world(self, ij: np.ndarray) -> np.ndarray:
        """World coordinates ``(..., 2)`` of the centres of cells ``(..., 2)``."""
        ij = np.asarray(ij, dtype=np.float64)
        if ij.ndim == 0 or ij.shape[-1] != 2:
            raise GridError(f"ij must have shape (..., 2), got {ij.shape}")
        out = np.empty_like(ij)
        out[..., 0] = self.x_min_m + (ij[..., 0] + 0.5) * self.resolution_m
        out[..., 1] = self.y_min_m + (ij[..., 1] + 0.5) * self.resolution_m
        return out

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """``(X, Y)`` arrays of shape ``shape`` with the world centre of each cell."""
        xs = self.x_min_m + (np.arange(self.nx) + 0.5) * self.resolution_m
        ys = self.y_min_m + (np.arange(self.ny) + 0.5) * self.resolution_m
        return np.meshgrid(xs, ys, indexing="ij")

    def check_layer(self, name: str, array: np.ndarray) -> np.ndarray:
        """Raise :class:`GridError` unless ``array`` has this grid's shape."""
        try:
            a = np.asarray(array)
        except ValueError:  # a ragged nested list
            raise GridError(f"layer '{name}' must be an array of shape {self.shape}, got a ragged "
                            f"{type(array).__name__}") from None
        if a.shape[:2] != self.shape:
            raise GridError(f"layer '{name}' has shape {a.shape}, grid {self.frame_id} needs {self.shape}")
        return a

    def same_as(self, other: "GridSpec", tol_m: float = 1e-9) -> bool:
        return (
            self.shape == other.shape
            and self.frame_id == other.frame_id
            and abs(self.x_min_m - other.x_min_m) <= tol_m
            and abs(self.y_min_m - other.y_min_m) <= tol_m
            and abs(self.resolution_m - other.resolution_m) <= tol_m
        )
