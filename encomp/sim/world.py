"""The simulated world: true 3-D geometry as triangle meshes in an Open3D
``RaycastingScene``, and ground-truth queries on it (simulator layer).

Ground truth here is what the robot never sees directly: true surface heights,
object footprints, 3-D line of sight and collisions. Perception, ATAVE and the
planners must never import this module; tests and evaluation compare their
outputs against it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import open3d as o3d

from encomp.errors import InputError
from encomp.grid import GridSpec
from encomp.sim.footprints import footprint_arrays, objects_clearance
from encomp.sim.scenario import COVER_KINDS, ObjectSpec, Scenario, Terrain

__all__ = ["World", "TerrainField"]

#: How far the terrain mesh extends beyond the world bounds, m (the LiDAR sees 100 m).
TERRAIN_MARGIN_M = 40.0


class TerrainField:
    """Analytic terrain height ``z(x, y)``: flat (0) or a sum of seeded Gaussian hills."""

    def __init__(self, terrain: Terrain, bounds_m: tuple[float, float, float, float]):
        self.terrain = terrain
        rng = np.random.default_rng(terrain.seed)
        n = terrain.n_hills if terrain.kind == "hills" else 0
        x0, y0, x1, y1 = bounds_m
        self.centers = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])
        self.sigmas = rng.uniform(terrain.sigma_m[0], terrain.sigma_m[1], n)
        self.amps = terrain.amplitude_m * rng.uniform(0.4, 1.0, n)
        if terrain.kind == "hills" and terrain.hills:
            h = np.asarray(terrain.hills, dtype=np.float64)
            self.centers = np.vstack([self.centers, h[:, :2]])
            self.sigmas = np.concatenate([self.sigmas, h[:, 2]])
            self.amps = np.concatenate([self.amps, h[:, 3]])

    def __call__(self, xy: np.ndarray) -> np.ndarray:
        """Terrain height (m) at world points ``(..., 2)``."""
        xy = np.asarray(xy, dtype=np.float64)
        z = np.zeros(xy.shape[:-1])
        for c, s, a in zip(self.centers, self.sigmas, self.amps):
            d2 = (xy[..., 0] - c[0]) ** 2 + (xy[..., 1] - c[1]) ** 2
            z += a * np.exp(-0.5 * d2 / (s * s))
        return z


def _ellipsoid(center, radii, resolution=8) -> o3d.geometry.TriangleMesh:
    m = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=resolution)
    v = np.asarray(m.vertices) * np.asarray(radii)[None] + np.asarray(center)[None]
    m.vertices = o3d.utility.Vector3dVector(v)
    return m


@dataclass(frozen=True)
class _MeshParts:
    vertices: np.ndarray  # (V, 3) float32
    triangles: np.ndarray  # (T, 3) uint32


class World:
    """True geometry of a scenario and ground-truth queries.

    Args:
        scenario: the scenario to build.
    Attributes:
        scene: the Open3D ``RaycastingScene`` (terrain + all objects).
        terrain: callable terrain height field.
        n_triangles: size of the scene.
    """

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.terrain = TerrainField(scenario.terrain, scenario.bounds_m)
        self._arrays = footprint_arrays(scenario.objects)
        meshes = [self._terrain_mesh()]
        self.object_base_z = np.zeros(len(scenario.objects))
        for k, o in enumerate(scenario.objects):
            m, base = self._object_mesh(o)
            self.object_base_z[k] = base
            meshes.append(m)
        verts, tris, off = [], [], 0
        for m in meshes:
            v = np.asarray(m.vertices, dtype=np.float32)
            t = np.asarray(m.triangles, dtype=np.uint32) + off
            verts.append(v)
            tris.append(t)
            off += len(v)
        self._parts = _MeshParts(np.vstack(verts), np.vstack(tris))
        self.n_triangles = len(self._parts.triangles)
        self.scene = o3d.t.geometry.RaycastingScene()
        tm = o3d.t.geometry.TriangleMesh()
        tm.vertex.positions = o3d.core.Tensor(self._parts.vertices)
        tm.triangle.indices = o3d.core.Tensor(self._parts.triangles)
        self.scene.add_triangles(tm)
        self.top_z_m = float(self._parts.vertices[:, 2].max())

    # ------------------------------------------------------------------ construction
    def _terrain_mesh(self) -> o3d.geometry.TriangleMesh:
        x0, y0, x1, y1 = self.scenario.bounds_m
        mgn = TERRAIN_MARGIN_M
        m = o3d.geometry.TriangleMesh()
        if self.scenario.terrain.kind == "flat" or len(self.terrain.amps) == 0:
            v = np.array([[x0 - mgn, y0 - mgn, 0], [x1 + mgn, y0 - mgn, 0], [x1 + mgn, y1 + mgn, 0], [x0 - mgn, y1 + mgn, 0]], float)
            t = np.array([[0, 1, 2], [0, 2, 3]])
        else:
            res = self.scenario.terrain.resolution_m
            xs = np.arange(x0 - mgn, x1 + mgn + 1e-9, res)
            ys = np.arange(y0 - mgn, y1 + mgn + 1e-9, res)
            X, Y = np.meshgrid(xs, ys, indexing="ij")
            Z = self.terrain(np.stack([X, Y], axis=-1))
            v = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
            nx, ny = X.shape
            idx = np.arange(nx * ny).reshape(nx, ny)
            a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
            c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
            t = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
        m.vertices = o3d.utility.Vector3dVector(v)
        m.triangles = o3d.utility.Vector3iVector(t.astype(np.int32))
        return m

    def _object_mesh(self, o: ObjectSpec) -> tuple[o3d.geometry.TriangleMesh, float]:
        cx, cy = o.center
        r = o.footprint_radius_m
        ring = np.array([[cx + r * math.cos(a), cy + r * math.sin(a)] for a in np.linspace(0, 2 * math.pi, 9)])
        ground = self.terrain(np.vstack([ring, [[cx, cy]]]))
        base = float(ground.min()) - 0.05  # sink slightly so no gap shows on slopes
        top_ref = float(ground.max())
        if o.is_box:
            lx, ly, h = o.size
            h_eff = h + (top_ref - base) if h > 0 else h  # height is above the highest ground point
            m = o3d.geometry.TriangleMesh.create_box(lx, ly, h_eff)
            m.translate((-lx / 2, -ly / 2, 0.0))
            R = m.get_rotation_matrix_from_xyz((0.0, 0.0, math.radians(o.yaw_deg)))
            m.rotate(R, center=(0.0, 0.0, 0.0))
            m.translate((cx, cy, base))
            return m, base
        if o.kind == "tree":
            m = o3d.geometry.TriangleMesh.create_cylinder(radius=o.trunk_radius_m, height=o.trunk_height_m + (top_ref - base), resolution=12, split=1)
            m.translate((cx, cy, base + 0.5 * (o.trunk_height_m + top_ref - base)))
            if o.canopy_radius_m > 0:
                z_lo = top_ref + o.canopy_base_m
                z_hi = top_ref + o.trunk_height_m + o.canopy_radius_m
                m += _ellipsoid((cx, cy, 0.5 * (z_lo + z_hi)), (o.canopy_radius_m, o.canopy_radius_m, 0.5 * (z_hi - z_lo)), 10)
            return m, base
        # bush, rock: ellipsoids standing on the ground
        h = o.height_m + (top_ref - base)
        return _ellipsoid((cx, cy, base + 0.5 * h), (o.radius_m, o.radius_m, 0.5 * h), 10), base

    # ------------------------------------------------------------------ queries
    def terrain_height(self, xy: np.ndarray) -> np.ndarray:
        """True terrain (bare ground) height, m, at world points ``(..., 2)``."""
        return self.terrain(xy)

    def cast_rays(self, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Hit parameter ``t`` (in units of the direction length; inf = no hit) of rays."""
        rays = np.hstack([origins, directions]).astype(np.float32)
        return self.scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()

    def line_of_sight(self, eyes: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """True 3-D line of sight between every eye ``(M, 3)`` and target ``(N, 3)``.

        Returns ``(M, N)`` bool: no triangle (terrain, building, trunk, canopy, ...)
        lies strictly between the eye and the target. Range and field of view are not
        applied here (see :class:`~encomp.sim.simulator.Simulator`).
        """
        eyes = np.atleast_2d(np.asarray(eyes, dtype=np.float64))
        targets = np.atleast_2d(np.asarray(targets, dtype=np.float64))
        if eyes.shape[-1] != 3 or targets.shape[-1] != 3:
            raise InputError(f"eyes and targets must be (M, 3) and (N, 3), got {eyes.shape}, {targets.shape}")
        o = np.repeat(eyes, len(targets), axis=0)
        d = np.tile(targets, (len(eyes), 1)) - o
        rays = np.hstack([o, d]).astype(np.float32)
        occ = self.scene.test_occlusions(o3d.core.Tensor(rays), tnear=1e-4, tfar=1.0 - 1e-4).numpy()
        return ~occ.reshape(len(eyes), len(targets))

    def line_of_sight_pairs(self, eyes: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """True 3-D line of sight between eye ``k`` and target ``k`` of ``(K, 3)`` arrays
        (pairs, not every combination as :meth:`line_of_sight`): ``(K,)`` bool."""
        eyes = np.asarray(eyes, dtype=np.float64)
        targets = np.asarray(targets, dtype=np.float64)
        if eyes.ndim != 2 or eyes.shape[-1] != 3 or targets.shape != eyes.shape:
            raise InputError(f"eyes and targets must both be (K, 3), got {eyes.shape}, {targets.shape}")
        rays = np.hstack([eyes, targets - eyes]).astype(np.float32)
        return ~self.scene.test_occlusions(o3d.core.Tensor(rays), tnear=1e-4, tfar=1.0 - 1e-4).numpy()

    def clearance(self, xy: np.ndarray) -> np.ndarray:
        """Distance (m) from points ``(N, 2)`` to the nearest solid object footprint (< 0 inside)."""
        return objects_clearance(self.scenario.objects, xy, self._arrays)[0]

    def collides(self, xy: np.ndarray, radius_m: float) -> bool:
        """Whether a disc of ``radius_m`` at ``xy`` (2,) touches a solid object footprint."""
        if not self.scenario.objects:
            return False
        return bool(self.clearance(np.asarray(xy, dtype=float)[None])[0] < radius_m)

    def surface_height(self, xy: np.ndarray) -> np.ndarray:
        """Height (m) of the highest surface above each point ``(N, 2)`` (ground or object top)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        z0 = self.top_z_m + 5.0
        o = np.column_stack([xy, np.full(len(xy), z0)])
        d = np.tile([0.0, 0.0, -1.0], (len(xy), 1))
        t = self.cast_rays(o, d)
        return np.where(np.isfinite(t), z0 - t, np.nan)

    def height_truth(self, grid: GridSpec, samples_per_cell: int = 4) -> np.ndarray:
        """True max surface height per cell, ``grid.shape``, m: the highest of
        ``samples_per_cell²`` vertical rays per cell (the paper's ``h_ij = max z``
        of a perfect sensor)."""
        s = samples_per_cell
        off = (np.arange(s) + 0.5) / s
        X, Y = grid.cell_centers()
        base_x = X - 0.5 * grid.resolution_m
        base_y = Y - 0.5 * grid.resolution_m
        px = base_x[..., None, None] + off[:, None] * grid.resolution_m
        py = base_y[..., None, None] + off[None, :] * grid.resolution_m
        pts = np.stack(np.broadcast_arrays(px, py), axis=-1).reshape(-1, 2)
        h = self.surface_height(pts).reshape(grid.shape + (s * s,))
        return np.nanmax(h, axis=-1)

    def footprint_fraction(self, grid: GridSpec, kinds: tuple[str, ...] = COVER_KINDS,
                           include_canopy: bool = False, samples_per_cell: int = 4) -> np.ndarray:
        """Fraction (0..1) of each cell covered by the true footprints of objects of
        ``kinds`` (trunks for trees unless ``include_canopy``)."""
        sel = tuple(o for o in self.scenario.objects if o.kind in kinds)
        if include_canopy:
            sel = tuple(
                ObjectSpec("bush", o.center, radius_m=max(o.canopy_radius_m, o.trunk_radius_m), height_m=1.0)
                if o.kind == "tree" else o for o in sel
            )
        if not sel:
            return np.zeros(grid.shape)
        s = samples_per_cell
        off = (np.arange(s) + 0.5) / s
        X, Y = grid.cell_centers()
        px = (X - 0.5 * grid.resolution_m)[..., None, None] + off[:, None] * grid.resolution_m
        py = (Y - 0.5 * grid.resolution_m)[..., None, None] + off[None, :] * grid.resolution_m
        pts = np.stack(np.broadcast_arrays(px, py), axis=-1).reshape(-1, 2)
        inside = np.zeros(len(pts), dtype=bool)
        for chunk in range(0, len(pts), 65536):
            d, _ = objects_clearance(sel, pts[chunk:chunk + 65536])
            inside[chunk:chunk + 65536] = d <= 0
        return inside.reshape(grid.shape + (s * s,)).mean(axis=-1)

    def footprint_mask(self, grid: GridSpec, kinds: tuple[str, ...] = COVER_KINDS,
                       include_canopy: bool = False, min_fraction: float = 0.25) -> np.ndarray:
        """Cells whose true footprint fraction is at least ``min_fraction`` (bool, ``grid.shape``)."""
        return self.footprint_fraction(grid, kinds, include_canopy) >= min_fraction

    def visibility_truth(self, grid: GridSpec, eyes: np.ndarray, target_height_m: float,
                         ranges_m: np.ndarray | None = None) -> np.ndarray:
        """Per eye, which cells' centres at ``target_height_m`` above the terrain are in
        true line of sight (and within ``ranges_m``): ``(M,) + grid.shape`` bool."""
        X, Y = grid.cell_centers()
        xy = np.column_stack([X.ravel(), Y.ravel()])
        tg = np.column_stack([xy, self.terrain_height(xy) + target_height_m])
        eyes = np.atleast_2d(eyes)
        vis = self.line_of_sight(eyes, tg)
        if ranges_m is not None:
            dist = np.linalg.norm(tg[None] - eyes[:, None], axis=-1)
            vis &= dist <= np.asarray(ranges_m, dtype=float)[:, None]
        # a target inside a solid object is not a place the robot can be
        vis &= (self.clearance(xy) > 0)[None]
        return vis.reshape((len(eyes),) + grid.shape)
