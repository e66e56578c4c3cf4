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

__all__ = ["GridSpec", "SNAP_CELLS"]

#: Tolerance (in cells) used to snap coordinates onto cell boundaries.
SNAP_CELLS = 1e-9


@dataclass(frozen=True)
class GridSpec:
    """A frozen 2-D grid in a named frame.

    Attributes:
        x_min_m, y_min_m: world coordinates of the lower-left corner of cell (0, 0), m.
        resolution_m: cell edge length δ, m (> 0).
        shape: ``(nx, ny)``: number of cells along x (axis 0) and y (axis 1).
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
        shape = self.shape
        if (
            not isinstance(shape, (tuple, list))
            or len(shape) != 2
            or any(isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n <= 0 for n in shape)
        ):
            raise GridError(f"GridSpec.shape must be two positive ints (nx, ny), got {shape!r}")
        object.__setattr__(self, "shape", (int(shape[0]), int(shape[1])))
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
        if not (x_max_m > x_min_m and y_max_m > y_min_m):
            raise GridError(
                f"bounds must satisfy x_max > x_min and y_max > y_min, got "
                f"({x_min_m}, {y_min_m}, {x_max_m}, {y_max_m})"
            )
        if not resolution_m > 0:
            raise GridError(f"resolution_m must be > 0, got {resolution_m!r}")
        nx = int(math.ceil((x_max_m - x_min_m) / resolution_m - SNAP_CELLS))
        ny = int(math.ceil((y_max_m - y_min_m) / resolution_m - SNAP_CELLS))
        return cls(x_min_m, y_min_m, resolution_m, (max(nx, 1), max(ny, 1)), frame_id)

    @classmethod
    def centered(cls, center_xy_m: tuple[float, float], size_m: float, resolution_m: float,
                 frame_id: str = "world") -> "GridSpec":
        """Square grid of ``size_m`` edge centred on ``center_xy_m``."""
        n = int(round(size_m / resolution_m))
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
        xy = np.asarray(xy_m, dtype=np.float64)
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
        a = np.asarray(array)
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
