"""Ground seen under a cover object's overhang (stage layer): a ground return whose LiDAR ray
passed beneath a cover point of its firing column lies under the object (the ground under a
bush's bulge), inside its footprint. See ``CoverConfig.overhang_reach_m``."""
from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from encomp.perception.config import CoverConfig
from encomp.perception.numeric import ScanPoints, fast_atan2

__all__ = ["UnderCoverRule", "find_ground_under_cover", "firing_column", "ground_under_cover"]

#: azimuth bin of one firing column, deg: the VLP-32C (the simulated sensor) fires every 0.2°
_AZ_STEP_DEG = 0.2
#: a cover point nearer to the sensor than the ground return by less than this (a wall's foot) does
#: not put it under cover, m
_MIN_GAP_M = 0.1
#: ground returns farther from the sensor are not tested, m: 90 % of the flagged returns inside a
#: footprint lie within 9.4 m while those outside reach 22 m; the cap keeps the test under 1 ms
_MAX_RANGE_M = 30.0
#: bound (rad) on |:func:`fast_atan2` − float32 atan2| used by :func:`firing_column` (measured max 1.9e-6)
_ATAN_SLACK = 1e-4


class UnderCoverRule(NamedTuple):
    """The settings of :func:`ground_under_cover`: the cover band's top ``band_m`` (m), the
    azimuth bin ``az_step`` (rad), the ``reach`` (m) a ray may pass beneath an object, the
    smallest gap ``min_gap`` (m) and the largest range ``max_range`` (m) tested."""

    band_m: float
    az_step: float
    reach: float
    min_gap: float
    max_range: float


def find_ground_under_cover(scan: ScanPoints, origin_m, config: CoverConfig) -> np.ndarray:
    """Ground returns of a processed scan (``scan``: its points and labels) seen under a cover
    object from the sensor at ``origin_m`` ``(x, y, z)`` (world, m): ``(N,)`` bool; all False
    when ``config.overhang_reach_m`` is 0 or the cloud is empty."""
    n = len(scan.points)
    if config.overhang_reach_m <= 0 or n == 0:
        return np.zeros(n, bool)
    o = np.asarray(origin_m, dtype=np.float64).ravel()
    rule = UnderCoverRule(float(config.band_m), math.radians(_AZ_STEP_DEG), float(config.overhang_reach_m),
                          float(_MIN_GAP_M), float(_MAX_RANGE_M))
    return ground_under_cover(tuple(scan), (float(o[0]), float(o[1]), float(o[2])), tuple(rule))


@nb.njit(cache=True)
def ground_under_cover(scan, origin, rule):
    """Ground returns seen *under* a cover object: mask ``(N,)``.

    Points are binned by azimuth about the sensor ``(ox, oy, oz)`` (``az_step`` rad
    bins: one firing column of a spinning LiDAR). A ground point ``g`` at horizontal
    range ``r_g`` is under cover when a cover point ``c`` of its column (in the cover
    band) lies nearer, ``min_gap ≤ r_g − r_c ≤ reach``, and above the ray to ``g``
    (``z_c`` over the ray's height at ``r_c``): the ray passed beneath the object,
    so ``g`` lies under its overhang (the bulge of a bush), inside its footprint.
    Not flagged when a cover point of that span lies below the ray by more than
    ``min_gap`` (the ray could not have passed: a solid down to the ground, as in
    a cloud that is not one sensor's first returns). A wall's foot has
    ``r_g ≈ r_c`` and is not flagged; ground seen over a low object has the
    object below the ray. Only ground points within ``max_range`` of the sensor
    and within ``reach`` (plus one 1 m cell) of a cover point in xy are tested.

    ``scan``: a :class:`~encomp.perception.numeric.ScanPoints` (its ``hag`` is not used);
    ``origin``: ``(ox, oy, oz)``, m; ``rule``: an :class:`UnderCoverRule`.
    """
    points, _, band_h, is_ground, is_cover = scan
    ox, oy, oz = origin
    band_m, az_step, reach, min_gap, max_range = rule
    n = points.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    nb_ = max(1, int(np.round(2.0 * np.pi / az_step)))
    # the cover points of the band and the ground points within range, in cloud order, and
    # the cover points' xy bounds
    mr2 = max_range * max_range
    cidx = np.empty(n, dtype=np.int64)
    gidx = np.empty(n, dtype=np.int64)
    m = 0
    ng = 0
    xlo = np.inf
    ylo = np.inf
    xhi = -np.inf
    yhi = -np.inf
    for k in range(n):
        # branch-free compaction (the flags are in random order to the branch predictor)
        f = is_cover[k] & (band_h[k] <= band_m)
        cidx[m] = k
        m += f
        dx = points[k, 0] - ox
        dy = points[k, 1] - oy
        gidx[ng] = k
        ng += is_ground[k] & (dx * dx + dy * dy <= mr2)
        if f:
            xlo = min(xlo, points[k, 0])
            xhi = max(xhi, points[k, 0])
            ylo = min(ylo, points[k, 1])
            yhi = max(yhi, points[k, 1])
    if m == 0:
        return out
    # coarse 1 m occupancy of the cover points, dilated by the reach
    pad = int(np.ceil(reach)) + 1
    gx0 = np.floor(xlo) - pad
    gy0 = np.floor(ylo) - pad
    gnx = int(xhi - gx0) + pad + 1
    gny = int(yhi - gy0) + pad + 1
    occ = np.zeros((gnx, gny), dtype=np.bool_)
    seed = np.zeros((gnx, gny), dtype=np.bool_)  # cells already dilated (cover points come in clumps)
    ccol = np.empty(m, dtype=np.int64)
    crng = np.empty(m)
    cnt = np.zeros(nb_ + 1, dtype=np.int64)
    rlo = np.full(nb_, np.inf)
    rhi = np.full(nb_, -np.inf)
    for q in range(m):
        k = cidx[q]
        i = int(points[k, 0] - gx0)
        j = int(points[k, 1] - gy0)
        if not seed[i, j]:
            seed[i, j] = True
            for a in range(i - pad + 1, i + pad):
                for b in range(j - pad + 1, j + pad):
                    occ[a, b] = True
        dx = points[k, 0] - ox
        dy = points[k, 1] - oy
        b = firing_column(dx, dy, az_step, nb_)
        ccol[q] = b
        cnt[b + 1] += 1
        rk = np.hypot(dx, dy)
        crng[q] = rk
        rlo[b] = min(rlo[b], rk)
        rhi[b] = max(rhi[b], rk)
    # counting sort by column (stable: cloud order within a column)
    for b in range(nb_):
        cnt[b + 1] += cnt[b]
    idx = np.empty(m, dtype=np.int64)
    cr = np.empty(m)
    fill = cnt[:nb_].copy()
    for q in range(m):
        b = ccol[q]
        idx[fill[b]] = cidx[q]
        cr[fill[b]] = crng[q]
        fill[b] += 1
    for g in range(ng):
        k = gidx[g]
        dx = points[k, 0] - ox
        dy = points[k, 1] - oy
        r2 = dx * dx + dy * dy
        i = int(np.floor(points[k, 0] - gx0))
        j = int(np.floor(points[k, 1] - gy0))
        if i < 0 or i >= gnx or j < 0 or j >= gny or not occ[i, j]:
            continue
        b = firing_column(dx, dy, az_step, nb_)
        if cnt[b + 1] == cnt[b]:
            continue
        # quick reject: no cover point of the column within [rg - reach, rg - min_gap]; first on
        # sqrt(dx² + dy²) (within 1e-14 m of the hypot here) with a 1e-9 m slack, then exactly
        ra = np.sqrt(r2)
        if ra - rlo[b] < min_gap - 1e-9 or ra - rhi[b] > reach + 1e-9:
            continue
        rg = np.hypot(dx, dy)
        if rg <= 1e-9 or rg - rlo[b] < min_gap or rg - rhi[b] > reach:
            continue
        above = False
        below = False
        for q in range(cnt[b], cnt[b + 1]):
            c = idx[q]
            rc = cr[q]
            gap = rg - rc
            if gap < min_gap or gap > reach:
                continue
            ray = oz + (points[k, 2] - oz) * (rc / rg)
            if points[c, 2] > ray:
                above = True
            elif points[c, 2] < ray - min_gap:
                below = True
                break
        out[k] = above and not below
    return out


@nb.njit(cache=True, inline="always")
def firing_column(dx, dy, az_step, nb_):
    """Firing column ``floor((atan2(dy, dx) + π)/az_step + ½) mod nb_`` of the offset ``(dx, dy) =
    (x − ox, y − oy)`` (m) from the sensor, with atan2 taken in float32 (error ~1e-7 rad against
    3.5e-3 rad bins, about twice as fast): the polynomial :func:`fast_atan2` decides where the bin
    is the same over ±``_ATAN_SLACK`` around it, else (near a bin edge, or at the sensor) the
    float32 atan2 does."""
    if dx * dx + dy * dy > 1e-12:
        a = fast_atan2(dy, dx)
        lo = int(np.floor((a - _ATAN_SLACK + np.pi) / az_step + 0.5))
        hi = int(np.floor((a + _ATAN_SLACK + np.pi) / az_step + 0.5))
        if lo == hi:
            return lo % nb_
    a = np.float64(np.arctan2(np.float32(dy), np.float32(dx)))
    return int(np.floor((a + np.pi) / az_step + 0.5)) % nb_
