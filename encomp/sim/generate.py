"""Procedural worlds for training data (``urban``, ``forest``, ``mixed``).

Generated worlds are never the shipped evaluation scenarios: they use their own
seeds and layouts. ``generate(kind, seed)`` is deterministic in ``seed``.
"""
from __future__ import annotations

import math

import numpy as np

from encomp.errors import InputError
from encomp.geometry import Pose2
from encomp.sim.scenario import ObjectSpec, Scenario, Terrain, ThreatSpec
from encomp.sim.footprints import objects_clearance

__all__ = ["generate", "KINDS", "place", "building", "wall", "box", "tree", "bush", "rock"]

KINDS = ("urban", "forest", "mixed")


def place(rng, objs: list, make, n: int, bounds, min_gap_m: float, tries: int = 40, keep_out=None) -> None:
    """Append up to ``n`` objects ``make(rng, center)`` to ``objs`` at uniform random centres
    inside ``bounds`` (x_min, y_min, x_max, y_max; 5 m from the edges), each at least
    ``min_gap_m`` plus its footprint radius from every object already there; a centre
    is tried ``tries`` times before that object is skipped. ``keep_out(center, obj)``,
    when given, rejects a candidate by returning True (e.g. a corridor kept clear)."""
    x0, y0, x1, y1 = bounds
    for _ in range(n):
        for _ in range(tries):
            c = (float(rng.uniform(x0 + 5, x1 - 5)), float(rng.uniform(y0 + 5, y1 - 5)))
            o = make(rng, c)
            if keep_out is not None and keep_out(c, o):
                continue
            if objs:
                d, _ = objects_clearance(tuple(objs), np.array([c]))
                if d[0] < o.footprint_radius_m + min_gap_m:
                    continue
            objs.append(o)
            break


# Object makers: ``make(rng, center)`` -> a random object of one kind at ``center`` (m).
def building(rng, c) -> ObjectSpec:
    return ObjectSpec("building", c, size=(float(rng.uniform(6, 20)), float(rng.uniform(6, 16)), float(rng.uniform(3, 12))),
                      yaw_deg=float(rng.choice([0.0, 90.0, rng.uniform(0, 180)])))


def wall(rng, c) -> ObjectSpec:
    return ObjectSpec("wall", c, size=(float(rng.uniform(5, 15)), 0.3, float(rng.uniform(1.2, 2.5))), yaw_deg=float(rng.uniform(0, 180)))


def box(rng, c) -> ObjectSpec:
    s = float(rng.uniform(1, 3))
    return ObjectSpec("box", c, size=(s, float(rng.uniform(1, 3)), float(rng.uniform(1.0, 2.5))), yaw_deg=float(rng.uniform(0, 90)))


def tree(rng, c) -> ObjectSpec:
    th = float(rng.uniform(3, 8))
    cr = float(rng.uniform(1.5, 3.5))
    return ObjectSpec("tree", c, trunk_radius_m=float(rng.uniform(0.15, 0.5)), trunk_height_m=th,
                      canopy_radius_m=cr, canopy_base_m=max(th - cr, 2.2))


def bush(rng, c) -> ObjectSpec:
    return ObjectSpec("bush", c, radius_m=float(rng.uniform(0.6, 1.8)), height_m=float(rng.uniform(0.7, 1.8)))


def rock(rng, c) -> ObjectSpec:
    return ObjectSpec("rock", c, radius_m=float(rng.uniform(0.4, 1.2)), height_m=float(rng.uniform(0.3, 1.0)))


def generate(kind: str, seed: int, size_m: float = 120.0) -> Scenario:
    """A random world of ``kind`` (urban | forest | mixed), ``size_m`` square."""
    if kind not in KINDS:
        raise InputError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    if not size_m >= 40:
        raise InputError(f"size_m must be >= 40, got {size_m!r}")
    rng = np.random.default_rng([int(seed), KINDS.index(kind), 7919])
    bounds = (0.0, 0.0, float(size_m), float(size_m))
    area = (size_m / 100.0) ** 2
    objs: list[ObjectSpec] = []

    if kind == "urban":
        terrain = Terrain("flat")
        place(rng, objs, building, int(12 * area), bounds, 4.0)
        place(rng, objs, wall, int(6 * area), bounds, 2.0)
        place(rng, objs, box, int(8 * area), bounds, 1.5)
        place(rng, objs, tree, int(10 * area), bounds, 1.5)
        place(rng, objs, bush, int(6 * area), bounds, 1.5)
    elif kind == "forest":
        terrain = Terrain("hills", seed=int(rng.integers(1 << 30)), n_hills=int(rng.integers(6, 16)),
                          amplitude_m=float(rng.uniform(1.0, 4.0)), sigma_m=(8.0, 25.0), resolution_m=1.0)
        place(rng, objs, tree, int(110 * area), bounds, 1.0)
        place(rng, objs, bush, int(40 * area), bounds, 1.0)
        place(rng, objs, rock, int(12 * area), bounds, 1.0)
    else:
        terrain = Terrain("hills", seed=int(rng.integers(1 << 30)), n_hills=int(rng.integers(3, 8)),
                          amplitude_m=float(rng.uniform(0.5, 2.0)), sigma_m=(10.0, 30.0), resolution_m=1.0)
        place(rng, objs, building, int(6 * area), bounds, 4.0)
        place(rng, objs, wall, int(4 * area), bounds, 2.0)
        place(rng, objs, tree, int(45 * area), bounds, 1.2)
        place(rng, objs, bush, int(20 * area), bounds, 1.0)
        place(rng, objs, rock, int(6 * area), bounds, 1.0)
    objects = tuple(objs)

    def free_point(margin=6.0):
        for _ in range(500):
            p = rng.uniform(margin, size_m - margin, 2)
            d, _ = objects_clearance(objects, p[None]) if objects else (np.array([np.inf]), None)
            if d[0] > 1.5:
                return (float(p[0]), float(p[1]))
        raise RuntimeError("no free point found")  # pragma: no cover

    start = free_point()
    for _ in range(200):
        goal = free_point()
        if math.dist(start, goal) >= 0.4 * size_m:
            break
    threats = []
    for _ in range(int(rng.integers(2, 5))):
        p = free_point(margin=3.0)
        if rng.random() < 0.3:
            q = free_point(margin=3.0)
            threats.append(ThreatSpec(waypoints=(p, q), speed_mps=float(rng.uniform(0.5, 1.5)),
                                      range_m=float(rng.uniform(40, 70)), fov_deg=float(rng.choice([120.0, 360.0]))))
        else:
            threats.append(ThreatSpec(waypoints=(p,), range_m=float(rng.uniform(40, 70)),
                                      fov_deg=float(rng.choice([120.0, 180.0, 360.0])),
                                      heading_deg=float(rng.uniform(-180, 180))))
    yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
    return Scenario(name=f"gen-{kind}-{seed}", seed=int(seed), time_limit_s=300.0, bounds_m=bounds, terrain=terrain,
                    objects=objects, threats=tuple(threats), start=Pose2(start[0], start[1], yaw), goal_xy=goal,
                    source=f"generate({kind!r}, {seed})")
