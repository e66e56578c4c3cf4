"""Point-cloud input: validation and real-format readers (stage layer).

Points are ``(N, 3)`` float64 x, y, z in metres, in whatever frame the
caller states (the pipeline wants the world frame). Rows with NaN or
infinite coordinates are *dropped* and counted (a real LiDAR reports no-return
beams that way); a wrong shape or type is an :class:`~encomp.errors.InputError`.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numba as nb
import numpy as np

from encomp.errors import InputError

__all__ = ["CleanCloud", "clean_points", "read_point_cloud", "SUPPORTED_SUFFIXES", "as_cloud_array", "bbox3",
           "finite_crop_bbox", "finite_rows"]

SUPPORTED_SUFFIXES = (".las", ".laz", ".pcd", ".ply")


@dataclass(frozen=True)
class CleanCloud:
    """A validated cloud.

    Attributes:
        points: ``(N, 3)`` float64, all finite.
        n_dropped: rows removed for NaN/inf coordinates.
    """

    points: np.ndarray
    n_dropped: int


def clean_points(points, name: str = "points") -> CleanCloud:
    """Validate ``points`` (array-like ``(N, 3)``; extra columns are ignored).

    Raises:
        InputError: not numeric, not 2-D, or fewer than 3 columns (message names
            ``name`` and the shape / dtype).
    """
    a = as_cloud_array(points, name)
    ok = finite_rows(a)
    n_bad = int(a.shape[0] - np.count_nonzero(ok))
    if n_bad:
        a = a[ok]
    return CleanCloud(a, n_bad)


def as_cloud_array(points, name: str = "points") -> np.ndarray:
    """``points`` as a C-contiguous ``(N, 3)`` float64 array (extra columns dropped), not yet
    checked for finite values (see :func:`clean_points`; raises the same errors)."""
    try:
        a = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a numeric (N, 3) array, got {type(points).__name__}") from None
    if a.ndim == 1 and a.size == 0:
        a = a.reshape(0, 3)
    if a.ndim != 2 or a.shape[1] < 3:
        raise InputError(f"{name} must have shape (N, 3), got {a.shape}")
    return np.ascontiguousarray(a[:, :3])


def _read_las(path: str) -> np.ndarray:
    import laspy

    try:
        with laspy.open(path) as f:
            las = f.read()
        xyz = np.column_stack([np.asarray(las.x, dtype=np.float64), np.asarray(las.y, dtype=np.float64),
                               np.asarray(las.z, dtype=np.float64)])
    except Exception as exc:  # laspy raises many types (LaspyException, ValueError, struct errors)
        raise InputError(f"path {path!r}: not a readable LAS/LAZ file ({type(exc).__name__}: {exc})") from None
    return xyz


_PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
              "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}


def _header_check(path: str, suffix: str) -> None:
    """Reject files Open3D would misread silently: wrong magic, or a body shorter
    than the header declares (Open3D pads a truncated ASCII PCD with zeros)."""
    with open(path, "rb") as fh:
        data = fh.read()
    bad = InputError
    if suffix == ".ply":
        if not data.startswith(b"ply"):
            raise bad(f"path {path!r}: not a PLY file (header {data[:16]!r})")
        end = data.find(b"end_header")
        if end < 0:
            raise bad(f"path {path!r}: PLY header has no end_header (truncated or malformed)")
        header = data[:end].decode("ascii", "replace").splitlines()
        body = data[data.index(b"\n", end) + 1:] if b"\n" in data[end:] else b""
        fmt = next((ln.split()[1] for ln in header if ln.startswith("format")), "ascii")
        n_vert, vsize, in_vertex = 0, 0, False
        for ln in header:
            parts = ln.split()
            if parts[:1] == ["element"]:
                in_vertex = len(parts) == 3 and parts[1] == "vertex"
                if in_vertex:
                    n_vert = int(parts[2])
            elif parts[:1] == ["property"] and in_vertex and len(parts) == 3:
                vsize += _PLY_SIZES.get(parts[1], 4)
        have = len(body.split(b"\n")) if fmt == "ascii" else len(body) // max(vsize, 1)
        if have < n_vert:
            raise bad(f"path {path!r}: PLY declares {n_vert} vertices but holds only {have} (truncated)")
        return
    # PCD
    end = data.find(b"\nDATA ")
    if end < 0 or b"FIELDS" not in data[:end]:
        raise bad(f"path {path!r}: not a PCD file (no FIELDS/DATA header; starts {data[:16]!r})")
    header = data[:end].decode("ascii", "replace").splitlines()
    line_end = data.find(b"\n", end + 1)
    kind = data[end + 6:line_end if line_end >= 0 else None].strip().decode("ascii", "replace")
    body = data[line_end + 1:] if line_end >= 0 else b""
    fields = {ln.split()[0]: ln.split()[1:] for ln in header if ln.split()}
    n = int(fields.get("POINTS", ["0"])[0])
    if kind == "ascii":
        have = sum(1 for ln in body.split(b"\n") if ln.strip())
    elif kind == "binary":
        size = sum(int(a) * int(b) for a, b in zip(fields.get("SIZE", []), fields.get("COUNT", ["1"] * 99)))
        have = len(body) // max(size, 1)
    else:  # binary_compressed: Open3D checks the compressed sizes itself
        have = n
    if have < n:
        raise bad(f"path {path!r}: PCD declares {n} points but holds only {have} (truncated)")


def _read_o3d(path: str) -> np.ndarray:
    import open3d as o3d

    suffix = os.path.splitext(path)[1].lower()
    _header_check(path, suffix)
    pcd = o3d.io.read_point_cloud(path, format=suffix[1:], print_progress=False)
    xyz = np.asarray(pcd.points, dtype=np.float64)
    declared = _declared_points(path, suffix)
    # Open3D reports a parse failure only on stderr and returns an empty cloud.
    if declared is not None and declared > 0 and len(xyz) != declared:
        raise InputError(f"path {path!r}: file declares {declared} points but {len(xyz)} could be read "
                         "(truncated or malformed)")
    return xyz.reshape(-1, 3)


def _declared_points(path: str, suffix: str) -> int | None:
    with open(path, "rb") as fh:
        head = fh.read(4096)
    for line in head.split(b"\n"):
        parts = line.strip().split()
        if suffix == ".pcd" and len(parts) == 2 and parts[0] == b"POINTS":
            return int(parts[1])
        if suffix == ".ply" and len(parts) == 3 and parts[:2] == [b"element", b"vertex"]:
            return int(parts[2])
    return None


def read_point_cloud(path) -> np.ndarray:
    """Read a LAS/LAZ (laspy) or PCD/PLY (Open3D) file into ``(N, 3)`` float64 (x, y, z in m).

    Raises:
        InputError: unknown suffix, missing file, or a file that cannot be parsed
            (truncated, wrong magic, fewer points than declared); the message names the path.
    """
    p = os.fspath(path)
    suffix = os.path.splitext(p)[1].lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise InputError(f"path {p!r}: unsupported point-cloud suffix {suffix!r} (supported: {SUPPORTED_SUFFIXES})")
    if not os.path.isfile(p):
        raise InputError(f"path {p!r}: no such file")
    if suffix in (".las", ".laz"):
        return _read_las(p)
    return _read_o3d(p)


@nb.njit(cache=True)
def finite_rows(a):
    """Boolean mask ``(N,)`` of the rows of ``(N, 3)`` ``a`` whose three entries are finite."""
    n = a.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for k in range(n):
        out[k] = np.isfinite(a[k, 0]) and np.isfinite(a[k, 1]) and np.isfinite(a[k, 2])
    return out


@nb.njit(cache=True)
def bbox3(points):
    """``(lo (3,), hi (3,))`` of ``(N ≥ 1, 3)`` points (numpy's axis-0 reductions are slow here)."""
    lo = points[0].copy()
    hi = points[0].copy()
    for k in range(1, points.shape[0]):
        for d in range(3):
            v = points[k, d]
            if v < lo[d]:
                lo[d] = v
            if v > hi[d]:
                hi[d] = v
    return lo, hi


@nb.njit(cache=True)
def finite_crop_bbox(a, crop, box):
    """One pass over ``(N, 3)`` ``a``: the rows to keep (finite, and with ``crop`` inside
    ``[x0, x1] × [y0, y1]`` with ``|z| ≤ zabs``, ``box = (x0, y0, x1, y1, zabs)``, m), the
    number of non-finite rows, the number of finite rows cropped, and ``(lo (3,), hi (3,))``
    of the kept rows (``inf`` / ``-inf`` when none)."""
    x0, y0, x1, y1, zabs = box
    n = a.shape[0]
    keep = np.empty(n, dtype=np.bool_)
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    n_bad = 0
    n_crop = 0
    for k in range(n):
        x = a[k, 0]
        y = a[k, 1]
        z = a[k, 2]
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
            keep[k] = False
            n_bad += 1
            continue
        if crop and not (x >= x0 and x <= x1 and y >= y0 and y <= y1 and abs(z) <= zabs):
            keep[k] = False
            n_crop += 1
            continue
        keep[k] = True
        if x < lo[0]:
            lo[0] = x
        if x > hi[0]:
            hi[0] = x
        if y < lo[1]:
            lo[1] = y
        if y > hi[1]:
            hi[1] = y
        if z < lo[2]:
            lo[2] = z
        if z > hi[2]:
            hi[2] = z
    return keep, n_bad, n_crop, lo, hi
