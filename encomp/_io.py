"""Atomic file writes with normal permissions (core layer, standard library only).

A reader never sees a half-written file: the data goes to a temporary file in the
target's folder, is flushed to disk (``fsync``), then renamed over the target
(``os.replace``, atomic on POSIX and Windows). The temporary file is created with
mode ``0o666`` filtered by the process umask, so the final file has the mode any
other new file gets (``0o644`` under umask ``022``), not ``tempfile.mkstemp``'s
``0o600``.
"""
from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

__all__ = ["write_atomic", "atomic_path"]


def _create_temp(path: Path) -> Path:
    """Create an empty, unique temporary file beside ``path`` (same suffix, so
    writers that pick a format by suffix still work). Mode: 0o666 & ~umask."""
    for _ in range(100):
        tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}-{secrets.token_hex(4)}{path.suffix}")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise FileExistsError(f"no free temporary name beside {path}")  # pragma: no cover


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(folder: Path) -> None:
    """Make the rename durable (best effort: not every platform opens folders)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path to write the content of ``path`` to; on a clean exit it is
    synced and renamed to ``path``, on an exception it is removed (``path`` untouched).

    For writers that take a file name (``savefig``, ``np.savez``, ``h5py.File``)::

        with atomic_path(out / "fig.png") as tmp:
            fig.savefig(tmp)

    The parent folder must exist. Raises what the file system raises (``OSError``).
    """
    path = Path(path)
    tmp = _create_temp(path)
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def write_atomic(path: str | os.PathLike, data: bytes | str, encoding: str = "utf-8") -> Path:
    """Write ``data`` (bytes, or text encoded with ``encoding``) to ``path`` atomically;
    returns ``path`` as a :class:`~pathlib.Path`. The parent folder must exist."""
    path = Path(path)
    raw = data.encode(encoding) if isinstance(data, str) else bytes(data)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(raw)
    return path
