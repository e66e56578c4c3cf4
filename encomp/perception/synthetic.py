"""Synthetic clouds for tests and benchmarks: boxes and cylinders on uneven terrain.

Points are sampled on surfaces (not ray cast): the ground everywhere, the side
faces and top of boxes, the mantle of cylinders, a canopy disk, grass. Every
function takes an explicit ``numpy.random.Generator``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from encomp.grid import GridSpec

__all__ = ["Terrain", "Box", "Cylinder", "Canopy", "SyntheticScene", "random_scene"]


@dataclass(frozen=True)
class Terrain:
    """``z = z0 + sx·x + sy·y + Σ a·exp(−|p − c|²/(2σ²))`` (m)."""

    z0_m: float = 0.0
    slope_x: float = 0.0
    slope_y: float = 0.0
    hills: tuple[tuple[float, float, float, float], ...] = ()  # (cx, cy, amplitude, sigma)

    def height(self, x, y):
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        z = self.z0_m + self.slope_x * x + self.slope_y * y
        for cx, cy, a, s in self.hills:
            z = z + a * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * s * s))
        return z


@dataclass(frozen=True)
class Box:
    """Axis-aligned box from the terrain at its centre up ``height_m`` (a wall, building, bush)."""

    cx: float
    cy: float
    sx: float
    sy: float
    height_m: float
    cover: bool = True

    def contains(self, x, y):
        return (np.abs(x - self.cx) <= self.sx / 2) & (np.abs(y - self.cy) <= self.sy / 2)

    def sample(self, rng, n, terrain: Terrain):
        base = float(terrain.height(self.cx, self.cy))
        per = np.array([self.sx, self.sx, self.sy, self.sy, self.sx * self.sy / self.height_m]) * self.height_m
        face = rng.choice(5, size=n, p=per / per.sum())
        u = rng.uniform(-0.5, 0.5, n)
        h = rng.uniform(0, self.height_m, n)
        x = np.where(face < 2, self.cx + u * self.sx, np.where(face == 2, self.cx - self.sx / 2, self.cx + self.sx / 2))
        y = np.where(face >= 2, self.cy + u * self.sy, np.where(face == 0, self.cy - self.sy / 2, self.cy + self.sy / 2))
        top = face == 4
        x[top] = self.cx + rng.uniform(-0.5, 0.5, top.sum()) * self.sx
        y[top] = self.cy + rng.uniform(-0.5, 0.5, top.sum()) * self.sy
        z = base + np.where(top, self.height_m, h)
        return np.column_stack([x, y, z])


@dataclass(frozen=True)
class Cylinder:
    """Vertical cylinder (a trunk) standing on the terrain."""

    cx: float
    cy: float
    radius_m: float
    height_m: float
    cover: bool = True

    def contains(self, x, y):
        return (x - self.cx) ** 2 + (y - self.cy) ** 2 <= self.radius_m ** 2

    def sample(self, rng, n, terrain: Terrain):
        base = float(terrain.height(self.cx, self.cy))
        a = rng.uniform(0, 2 * np.pi, n)
        return np.column_stack([self.cx + self.radius_m * np.cos(a), self.cy + self.radius_m * np.sin(a),
                                base + rng.uniform(0, self.height_m, n)])


@dataclass(frozen=True)
class Canopy:
    """A floating disk of foliage ``z_low..z_high`` above the terrain (not cover on its own)."""

    cx: float
    cy: float
    radius_m: float
    z_low_m: float
    z_high_m: float
    cover: bool = False

    def contains(self, x, y):
        return np.zeros(np.shape(x), bool)

    def sample(self, rng, n, terrain: Terrain):
        r = self.radius_m * np.sqrt(rng.uniform(0, 1, n))
        a = rng.uniform(0, 2 * np.pi, n)
        x, y = self.cx + r * np.cos(a), self.cy + r * np.sin(a)
        return np.column_stack([x, y, terrain.height(x, y) + rng.uniform(self.z_low_m, self.z_high_m, n)])


@dataclass
class SyntheticScene:
    """A terrain with objects; ``sample`` draws a cloud, ``footprint_mask`` / ``height_truth`` give truth."""

    terrain: Terrain
    objects: list = field(default_factory=list)
    bounds: tuple[float, float, float, float] = (-50.0, -50.0, 50.0, 50.0)
    grass_m: float = 0.0

    def sample(self, rng: np.random.Generator, n_points: int = 57_600, object_share: float = 0.3,
               noise_m: float = 0.01) -> np.ndarray:
        """``(n_points, 3)`` cloud: ``object_share`` of the points on objects (by area), the rest ground."""
        objs = self.objects
        n_obj = int(n_points * object_share) if objs else 0
        n_gnd = n_points - n_obj
        x0, y0, x1, y1 = self.bounds
        x = rng.uniform(x0, x1, n_gnd * 2)
        y = rng.uniform(y0, y1, n_gnd * 2)
        inside = np.zeros(len(x), bool)
        for o in objs:
            inside |= o.contains(x, y)
        x, y = x[~inside][:n_gnd], y[~inside][:n_gnd]
        z = self.terrain.height(x, y)
        if self.grass_m > 0:
            z = z + rng.uniform(0, self.grass_m, len(z))
        parts = [np.column_stack([x, y, z])]
        if objs:
            area = np.array([_surface(o) for o in objs])
            counts = rng.multinomial(n_obj, area / area.sum())
            parts += [o.sample(rng, k, self.terrain) for o, k in zip(objs, counts) if k]
        pts = np.concatenate(parts)
        pts += rng.normal(0, noise_m, pts.shape)
        return pts[rng.permutation(len(pts))]

    def footprint_mask(self, grid: GridSpec, cover_only: bool = True) -> np.ndarray:
        """True where a cell centre lies in an object footprint (cover objects only by default)."""
        X, Y = grid.cell_centers()
        m = np.zeros(grid.shape, bool)
        for o in self.objects:
            if o.cover or not cover_only:
                m |= o.contains(X, Y)
        return m


def _surface(o) -> float:
    if isinstance(o, Box):
        return 2 * (o.sx + o.sy) * o.height_m + o.sx * o.sy
    if isinstance(o, Cylinder):
        return 2 * np.pi * o.radius_m * o.height_m
    return np.pi * o.radius_m ** 2


def random_scene(rng: np.random.Generator, n_objects: int = 30, extent_m: float = 50.0) -> SyntheticScene:
    """A hilly, sloped scene with walls, boxes, trunks, bushes and canopies (benchmarks)."""
    terrain = Terrain(0.0, 0.05, -0.03, ((10.0, 15.0, 2.0, 8.0), (-20.0, -10.0, 1.5, 6.0)))
    objs = []
    for _ in range(n_objects):
        cx, cy = rng.uniform(-extent_m * 0.9, extent_m * 0.9, 2)
        k = rng.integers(4)
        if k == 0:
            objs.append(Box(cx, cy, rng.uniform(2, 10), rng.uniform(0.3, 0.6), rng.uniform(1.5, 3)))
        elif k == 1:
            objs.append(Box(cx, cy, rng.uniform(3, 8), rng.uniform(3, 8), rng.uniform(3, 8)))
        elif k == 2:
            objs.append(Cylinder(cx, cy, rng.uniform(0.15, 0.4), rng.uniform(3, 8)))
            objs.append(Canopy(cx, cy, rng.uniform(2, 4), 4.0, 7.0))
        else:
            objs.append(Box(cx, cy, rng.uniform(0.8, 2), rng.uniform(0.8, 2), rng.uniform(0.7, 1.5)))
    return SyntheticScene(terrain, objs, (-extent_m, -extent_m, extent_m, extent_m), grass_m=0.08)


def lattice_ground(x0: float, x1: float, y0: float, y1: float, step_m: float, terrain: Terrain = Terrain(),
                   exclude=()) -> np.ndarray:
    """Ground points on a regular lattice ``[x0, x1) × [y0, y1)`` offset by half a step
    (so no point sits on a cell boundary of a grid aligned to ``step_m``); points
    inside any ``(xa, xb, ya, yb)`` rectangle of ``exclude`` are left out."""
    xs = np.arange(x0 + step_m / 2, x1, step_m)
    ys = np.arange(y0 + step_m / 2, y1, step_m)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    X, Y = X.ravel(), Y.ravel()
    keep = np.ones(len(X), bool)
    for xa, xb, ya, yb in exclude:
        keep &= ~((X >= xa) & (X <= xb) & (Y >= ya) & (Y <= yb))
    X, Y = X[keep], Y[keep]
    return np.column_stack([X, Y, terrain.height(X, Y)])


def lattice_box(xa: float, xb: float, ya: float, yb: float, z0: float, height_m: float, step_m: float,
                top: bool = True) -> np.ndarray:
    """Points on the four side faces (and the top) of an axis-aligned box, on a lattice."""
    zs = np.arange(z0 + step_m / 2, z0 + height_m, step_m)
    xs = np.arange(xa, xb + 1e-9, step_m)
    ys = np.arange(ya, yb + 1e-9, step_m)
    parts = []
    for x in (xa, xb):
        Y, Z = np.meshgrid(ys, zs, indexing="ij")
        parts.append(np.column_stack([np.full(Y.size, x), Y.ravel(), Z.ravel()]))
    for y in (ya, yb):
        X, Z = np.meshgrid(xs, zs, indexing="ij")
        parts.append(np.column_stack([X.ravel(), np.full(X.size, y), Z.ravel()]))
    if top:
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        parts.append(np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, z0 + height_m)]))
    return np.concatenate(parts)
