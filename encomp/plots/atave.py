"""ATAVE threat maps (plotting layer): belief p_t, τ and φ over the map, like the
paper's threat-map figure (darker = higher threat), with routes overlaid."""
from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import LogNorm

from encomp._io import atomic_path
from encomp.grid import GridSpec

__all__ = ["draw_atave", "save_atave_figure"]


def draw_atave(axes, grid: GridSpec, belief: np.ndarray, tau: np.ndarray, phi: np.ndarray,
               vantage_xy: np.ndarray | None = None, threats_xy: np.ndarray | None = None,
               routes=None, height: np.ndarray | None = None, title: str | None = None):
    """Three panels on ``axes`` (3 matplotlib axes): belief (log scale), τ, φ.

    Layers are ``grid.shape`` arrays indexed ``[i, j]`` (drawn transposed, north up).
    ``routes``: list of ``(label, (N, 2) xy, color)``.
    """
    ext = grid.extent_m
    b = np.clip(belief, 1e-6, 1.0)
    panels = [
        (b, "threat belief $p_t(c)$", "magma_r", LogNorm(vmin=1e-6, vmax=1.0)),
        (tau, r"$\tau(c) = \max_j v(c, v_j)\,p_t(v_j)$", "magma_r", None),
        (phi, r"$\varphi = \rho\,(1 - M_c)\,M_g$", "magma_r", None),
    ]
    for ax, (arr, name, cmap, norm) in zip(axes, panels):
        kw = {"norm": norm} if norm is not None else {"vmin": 0.0, "vmax": max(float(np.nanmax(arr)), 1e-9)}
        im = ax.imshow(arr.T, origin="lower", extent=ext, cmap=cmap, interpolation="nearest", **kw)
        plt.colorbar(im, ax=ax, fraction=0.046, pad=0.02)
        if height is not None and np.isfinite(height).any():
            X, Y = grid.cell_centers()
            ax.contour(X, Y, height, levels=[np.nanmin(height) + 1.0], colors="#3b7dd8", linewidths=0.4, alpha=0.7)
        if vantage_xy is not None and len(vantage_xy):
            ax.plot(vantage_xy[:, 0], vantage_xy[:, 1], "x", color="cyan", ms=7, mew=1.5, label="vantage points")
        if threats_xy is not None and len(threats_xy):
            ax.plot(threats_xy[:, 0], threats_xy[:, 1], "*", color="red", mec="k", ms=9, label="threat (truth)")
        for label, xy, color in routes or []:
            xy = np.asarray(xy)
            ax.plot(xy[:, 0], xy[:, 1], color=color, lw=1.6, label=label)
        ax.set_title(name, fontsize=10)
        ax.set_xlim(ext[0], ext[1])
        ax.set_ylim(ext[2], ext[3])
        ax.set_aspect("equal")
        ax.set_xlabel("x east (m)")
    axes[0].set_ylabel("y north (m)")
    axes[0].legend(loc="lower left", fontsize=6, framealpha=0.8)
    if title:
        axes[0].figure.suptitle(title, fontsize=11)
    return axes


def save_atave_figure(path: str | Path, grid: GridSpec, belief, tau, phi, dpi: int = 120, **kw) -> Path:
    """Write the three ATAVE panels to ``path`` (PNG, written atomically)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 3, figsize=(17, 5.6))
    draw_atave(axes, grid, belief, tau, phi, **kw)
    fig.tight_layout()
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi)
    finally:
        plt.close(fig)
    return path
