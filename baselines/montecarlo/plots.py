"""Figures of the paper report (matplotlib, Agg backend, PNG files)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from ssap_env.attitude import dcm_from_quat, euler313_from_dcm  # noqa: E402
from ssap_env.files import atomic_write  # noqa: E402
from ssap_env.layout import STATE

__all__ = ["pdf_figure", "scatter_figure", "history_figure", "tf_map_figure", "admissible_region_figure",
           "save_figure", "plt"]

FloatArray = NDArray[np.float64]


def save_figure(fig: Any, path: Path) -> None:
    """Save as PNG atomically (:func:`ssap_env.files.atomic_write`) and close the figure."""
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight"))
    finally:
        plt.close(fig)


def pdf_figure(results: Mapping[str, FloatArray], labels: Mapping[str, str], path: Path, title: str) -> None:
    """PDFs of t_f (abscissa in hundreds of seconds, as the paper's Figs. 7-8)."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, t_f in results.items():
        t = t_f[np.isfinite(t_f)] / 100.0
        ax.hist(t, bins=60, range=(0, 10), density=True, histtype="step", lw=1.6, label=labels[name])
    ax.set_xlabel("t_f (100 s)")
    ax.set_ylabel("PDF")
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    save_figure(fig, path)


def scatter_figure(results: Mapping[str, tuple[FloatArray, FloatArray]], labels: Mapping[str, str], path: Path,
                   title: str) -> None:
    """t_f against initial error Delta-theta with 10/50/90 % lines (Figs. 9-10)."""
    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 3.8), sharey=True)
    axes = np.atleast_1d(axes)
    bins = np.linspace(0, 180, 19)
    for ax, (name, (dtheta, t_f)) in zip(axes, results.items(), strict=True):
        ok = np.isfinite(t_f)
        d = np.degrees(dtheta[ok])
        t = t_f[ok]
        ax.plot(d, t, ".", color="0.7", ms=1.5, rasterized=True)
        centers, lines = [], []
        for lo, hi in zip(bins[:-1], bins[1:], strict=True):
            sel = (d >= lo) & (d < hi)
            if sel.sum() >= 20:
                centers.append(0.5 * (lo + hi))
                lines.append(np.percentile(t[sel], [10, 50, 90]))
        if lines:
            arr = np.array(lines)
            ax.plot(centers, arr[:, 1], "k-", lw=1.8, label="50 %")
            ax.plot(centers, arr[:, 0], "k--", lw=1.0, label="10 / 90 %")
            ax.plot(centers, arr[:, 2], "k--", lw=1.0)
        ax.set_xlabel("initial error (deg)")
        ax.set_title(labels[name])
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("t_f (s)")
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(loc="upper left")
    fig.suptitle(title)
    save_figure(fig, path)


def history_figure(hist: Mapping[str, FloatArray], c_in: FloatArray, path: Path, title: str) -> None:
    """Rates, 3-1-3 angles (relative to F_I), motor torques and wheel momenta against time."""
    t, x = hist["t"], hist["x"]
    t_bi = np.swapaxes(np.einsum("ij,njk->nik", c_in, dcm_from_quat(x[:, STATE["attitude"]])), -1, -2)
    euler = np.degrees(euler313_from_dcm(t_bi))
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    ax = axes[0, 0]
    for j, name in enumerate(["w1", "w2", "w3"]):
        ax.plot(t, np.degrees(x[:, STATE["rates"]][:, j]), label=name)
    ax.set_ylabel("rate (deg/s)")
    ax = axes[0, 1]
    for j, name in enumerate(["Psi", "Theta", "Phi"]):
        ax.plot(t, euler[:, j], label=name)
    ax.set_ylabel("3-1-3 angle (deg)")
    ax = axes[1, 0]
    ax.plot(t, 1e3 * hist["torque"][:, 0], label="g1")
    ax.plot(t, 1e3 * hist["torque"][:, 1], label="g2")
    ax.set_ylabel("motor torque (mN m)")
    ax = axes[1, 1]
    for j, name in enumerate(["h1", "h2"]):
        ax.plot(t, x[:, STATE["wheel_momentum"]][:, j], label=name)
    ax.set_ylabel("wheel momentum (N m s)")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(title)
    save_figure(fig, path)


def tf_map_figure(alpha_deg: FloatArray, beta_deg: FloatArray, t_f: FloatArray, path: Path, title: str,
                  marks: Sequence[tuple[str, float, float]]) -> None:
    """Contour map of t_f over the initial (beta0, alpha0) of rest-to-rest maneuvers (Fig. 4a)."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    grid = np.where(np.isfinite(t_f), t_f, np.nan)
    cs = ax.contourf(beta_deg, alpha_deg, grid, levels=np.arange(0, 651, 50), cmap="viridis", extend="max")
    fig.colorbar(cs, ax=ax, label="t_f (s)")
    for name, a, b in marks:
        ax.plot(b, a, "^", color="white" if name == "B" else "k", mec="k", ms=9)
        ax.annotate(name, (b, a), textcoords="offset points", xytext=(6, 6), color="w", fontsize=11)
    ax.set_xlabel("initial azimuth beta0 (deg)")
    ax.set_ylabel("initial elevation alpha0 (deg)")
    ax.set_title(title)
    save_figure(fig, path)


def admissible_region_figure(lambdas_deg: Sequence[float], path: Path) -> None:
    """Admissible (dark) and forbidden (light) target directions on the sphere (Fig. 2)."""
    fig, axes = plt.subplots(1, len(lambdas_deg), figsize=(3.2 * len(lambdas_deg), 3.4),
                             subplot_kw={"projection": "3d"})
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 80), np.linspace(-math.pi / 2, math.pi / 2, 60))
    xs, ys, zs = np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)
    for ax, lam in zip(np.atleast_1d(axes), lambdas_deg, strict=True):
        ok = np.abs(v) <= math.radians(90.0 - abs(lam))
        colors = np.where(ok[..., None], np.array([0.1, 0.1, 0.1, 1.0]), np.array([0.8, 0.8, 0.8, 1.0]))
        ax.plot_surface(xs, ys, zs, facecolors=colors, rstride=1, cstride=1, linewidth=0, shade=False)
        ax.quiver(0, 0, 0, 0, 0, 1.5, color="tab:purple")
        ax.text(0, 0, 1.6, "H", color="tab:purple")
        ax.set_box_aspect((1, 1, 1))
        ax.set_axis_off()
        ax.set_title(f"lambda = {lam:g} deg")
    save_figure(fig, path)
