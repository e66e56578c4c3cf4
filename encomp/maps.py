"""Map layers on one grid (core layer).

A :class:`MultiMap` is a set of named float layers sharing one
:class:`~encomp.grid.GridSpec`. Standard layer names (the paper's maps):

=============== ============================================================
``height``      max z per cell, m; NaN where unobserved
``cover``       cover density ``c_ij = |P^c_ij| / |P_ij|`` in [0, 1]; NaN unobserved
``shelter``     cover spread over a radius around cover objects, [0, 1]
``goal_dist``   distance to the goal normalized to [0, 1] over the map
``goal_angle``  angle to the goal, rad, ``atan2(y_j - y_g, x_i - x_g)``
``traversable`` 1 traversable, 0 not, NaN unknown
``underside``   lowest non-ground return above the ground, m (canopy base); NaN none
``belief``      threat belief ``p_t(c)``
``tau``, ``phi`` ATAVE layers
=============== ============================================================

Layers are stored as ``float32``/``float64`` arrays of shape ``grid.shape``
indexed ``[i, j]`` (axis 0 along x, see :mod:`encomp.grid`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator, Mapping

import numpy as np

from encomp.errors import GridError
from encomp.grid import GridSpec

__all__ = ["MultiMap", "STANDARD_LAYERS"]

STANDARD_LAYERS = (
    "height", "cover", "shelter", "goal_dist", "goal_angle", "traversable", "belief", "tau", "phi",
)


@dataclass(frozen=True)
class MultiMap:
    """Named layers on one grid. The mapping is frozen; use :meth:`with_layers` to add.

    Args:
        grid: the grid every layer lives on.
        layers: name -> array of shape ``grid.shape``.
    """

    grid: GridSpec
    layers: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.grid, GridSpec):
            raise GridError(f"MultiMap.grid must be a GridSpec, got {type(self.grid).__name__}")
        checked = {}
        for name, arr in dict(self.layers).items():
            if not isinstance(name, str) or not name:
                raise GridError(f"MultiMap layer names must be non-empty strings, got {name!r}")
            try:
                a = np.asarray(arr)
            except ValueError:  # a ragged nested list
                raise GridError(f"MultiMap layer '{name}' must be an array of shape {self.grid.shape}, "
                                f"got a ragged {type(arr).__name__}") from None
            if a.shape != self.grid.shape:
                raise GridError(f"MultiMap layer '{name}' has shape {a.shape}, grid needs {self.grid.shape}")
            if not np.issubdtype(a.dtype, np.number) and a.dtype != bool:
                raise GridError(f"MultiMap layer '{name}' must be numeric, got dtype {a.dtype}")
            checked[name] = a
        object.__setattr__(self, "layers", checked)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.layers[name]
        except KeyError:
            raise KeyError(f"MultiMap has no layer '{name}' (has: {sorted(self.layers)})") from None

    def __contains__(self, name: object) -> bool:
        return name in self.layers

    def __iter__(self) -> Iterator[str]:
        return iter(self.layers)

    def get(self, name: str, default: np.ndarray | None = None) -> np.ndarray | None:
        return self.layers.get(name, default)

    def with_layers(self, **new: np.ndarray) -> "MultiMap":
        """A new map with ``new`` layers added or replaced (arrays are not copied)."""
        merged = dict(self.layers)
        merged.update(new)
        return MultiMap(self.grid, merged)

    def stack(self, names: tuple[str, ...] | list[str], nan_value: float = 0.0) -> np.ndarray:
        """``(len(names), nx, ny)`` float32 stack of layers, NaN replaced by ``nan_value``."""
        out = np.stack([np.asarray(self[n], dtype=np.float32) for n in names])
        return np.nan_to_num(out, nan=nan_value, posinf=nan_value, neginf=nan_value)

    def sample(self, name: str, xy_m: np.ndarray, fill: float = np.nan) -> np.ndarray:
        """Nearest-cell values of layer ``name`` at world points ``(..., 2)``; ``fill`` outside."""
        ij = self.grid.world_to_cell(xy_m)
        ok = self.grid.in_bounds(ij)
        layer = self[name]
        out = np.full(ij.shape[:-1], fill, dtype=np.float64)
        out[ok] = layer[ij[ok][:, 0], ij[ok][:, 1]]
        return out
