"""Map-layer figures (top layer): one PNG per layer, north up, NaN (unobserved) grey."""
from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from encomp._io import atomic_path  # noqa: E402
from encomp.maps import MultiMap  # noqa: E402

__all__ = ["save_layer_png", "save_layers_png", "save_comparison_png"]

_CMAPS = {"height": "terrain", "cover": "viridis", "shelter": "magma", "traversable": "RdYlGn",
          "goal_dist": "cividis", "goal_angle": "twilight", "ground": "terrain", "count": "gray_r",
          "underside": "terrain"}
_RANGES = {"cover": (0, 1), "shelter": (0, 1), "traversable": (0, 1), "goal_dist": (0, 1),
           "goal_angle": (-np.pi, np.pi)}


def _atomic_savefig(fig, path: str) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight")


def save_layer_png(mm: MultiMap, name: str, path: str, title: str | None = None) -> str:
    """Draw layer ``name`` of ``mm`` to ``path`` (PNG, written atomically); returns the path."""
    a = np.asarray(mm[name], dtype=np.float64)
    fig, ax = plt.subplots(figsize=(6, 5))
    cmap = plt.get_cmap(_CMAPS.get(name, "viridis")).copy()
    cmap.set_bad("0.75")
    vmin, vmax = _RANGES.get(name, (None, None))
    im = ax.imshow(np.ma.masked_invalid(a).T, origin="lower", extent=mm.grid.extent_m, cmap=cmap,
                   vmin=vmin, vmax=vmax, interpolation="nearest")
    fig.colorbar(im, ax=ax, shrink=0.8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"{name} (grey: unobserved)")
    _atomic_savefig(fig, path)
    plt.close(fig)
    return path


def save_layers_png(mm: MultiMap, out_dir: str, names=None, prefix: str = "") -> list[str]:
    """One PNG per layer into ``out_dir`` (created); returns the paths."""
    os.makedirs(out_dir, exist_ok=True)
    return [save_layer_png(mm, n, os.path.join(out_dir, f"{prefix}{n}.png")) for n in (names or list(mm.layers))]


def save_comparison_png(panels: list[tuple[str, np.ndarray, tuple]], extent, path: str,
                        suptitle: str = "") -> str:
    """Side-by-side panels ``(title, layer[i, j], (vmin, vmax, cmap))`` on one extent."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 4.6))
    for ax, (title, a, (vmin, vmax, cm)) in zip(np.atleast_1d(axes), panels):
        if cm == "tab10_4":  # four categories: open, false, missed, hit
            from matplotlib.colors import ListedColormap

            cmap = ListedColormap(["#dddddd", "#d62728", "#1f77b4", "#2ca02c"])
        else:
            cmap = plt.get_cmap(cm).copy()
        cmap.set_bad("white")
        im = ax.imshow(np.ma.masked_invalid(np.asarray(a, dtype=float)).T, origin="lower", extent=extent,
                       cmap=cmap, vmin=vmin, vmax=vmax, interpolation="nearest")
        ax.set_title(title)
        ax.set_xlabel("x (m)")
        fig.colorbar(im, ax=ax, shrink=0.8)
    if suptitle:
        fig.suptitle(suptitle)
    _atomic_savefig(fig, path)
    plt.close(fig)
    return path
