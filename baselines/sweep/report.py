"""Summary table (Markdown + JSON) and heat maps of 2-D slices of a finished sweep."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from baselines.sweep.spec import Point, SweepSpec  # noqa: E402
from ssap_env.files import atomic_write  # noqa: E402

__all__ = ["point_statistics", "write_summary", "heat_maps"]

STAT_COLUMNS = ("runs", "converged", "t_f_mean", "t_f_std", "t_f_p10", "t_f_p50", "t_f_p90", "t_f_max",
                "max_wheel_momentum_max", "torque_limited_time_mean", "final_attitude_error_max_deg")
#: heat-map panels: summary column, colour-bar label
PANELS = (("t_f_p50", "t_f median (s)"), ("t_f_p90", "t_f p90 (s)"), ("converged", "converged fraction"))


def point_statistics(point: Point, cols: dict[str, np.ndarray] | None) -> dict[str, Any]:
    """Statistics of one point's runs (t_f over converged runs); an infeasible point has runs = 0."""
    row: dict[str, Any] = {"point": point.index, "feasible": point.feasible}
    nan = math.nan
    if cols is None or len(cols["t_f"]) == 0:
        return {**row, **{k: nan for k in STAT_COLUMNS}, "runs": 0}
    t_f = cols["t_f"]
    ok = np.isfinite(t_f)
    t = t_f[ok]
    p10, p50, p90 = np.percentile(t, [10, 50, 90]) if len(t) else (nan, nan, nan)
    return {**row, "runs": int(len(t_f)), "converged": float(ok.mean()),
            "t_f_mean": float(t.mean()) if len(t) else nan, "t_f_std": float(t.std()) if len(t) else nan,
            "t_f_p10": float(p10), "t_f_p50": float(p50), "t_f_p90": float(p90),
            "t_f_max": float(t.max()) if len(t) else nan,
            "max_wheel_momentum_max": float(cols["max_wheel_momentum"].max()),
            "torque_limited_time_mean": float(cols["torque_limited_time"].mean()),
            "final_attitude_error_max_deg": float(np.degrees(cols["final_attitude_error"].max()))}


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def write_summary(spec: SweepSpec, rows: list[dict[str, Any]], out: Path) -> None:
    """``summary.json`` (every point's parameters and statistics) and ``summary.md`` (the varied ones)."""
    full = [{**{n: spec.points[r["point"]].values[n] for n in spec.varied}, **r} for r in rows]
    doc = {"name": spec.name, "fingerprint": spec.fingerprint(), "design": spec.design, "runs_per_point": spec.runs,
           "seed": spec.seed, "t_max": spec.t_max, "varied": spec.varied, "points": full}
    text = json.dumps(doc, indent=1, default=str, allow_nan=True) + "\n"
    atomic_write(out / "summary.json", lambda tmp: Path(tmp).write_text(text))
    head = ["point", *spec.varied, "feasible", *STAT_COLUMNS]
    lines = [f"# Sweep {spec.name}", "",
             f"{len(spec.points)} points x {spec.runs} runs, seed {spec.seed}, t_max {spec.t_max:g} s; t_f statistics "
             "over converged runs (s); converged = fraction with t_f <= t_max; infeasible points (Eq. 11) have "
             "no runs.",
             "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in full:
        lines.append("| " + " | ".join(_fmt(r[k]) for k in head) + " |")
    md = "\n".join(lines) + "\n"
    atomic_write(out / "summary.md", lambda tmp: Path(tmp).write_text(md))


def _slice(spec: SweepSpec, x: str, y: str, rows: list[dict[str, Any]]) -> tuple[list[Any], list[Any], dict[str, Any]]:
    """Grid axes of x and y and the rows with the other varied parameters at the slice values."""
    at = {n: spec.slice_at.get(n, spec.points[0].values[n]) for n in spec.varied if n not in (x, y)}
    sel = {}
    for r in rows:
        v = spec.points[r["point"]].values
        if all(v[n] == a for n, a in at.items()):
            sel[(v[x], v[y])] = r
    xs = sorted({k[0] for k in sel})
    ys = sorted({k[1] for k in sel})
    return xs, ys, {"at": at, "cells": sel}


#: axis labels with units (other names are shown as they are)
LABELS = {"residual_momentum": "H0 (N m s)", "max_torque": "g_max (N m)", "max_wheel_momentum": "h_max (N m s)",
          "sensor_elevation_deg": "sensor elevation lambda (deg)",
          "target_elevation_deg": "target elevation alpha (deg)",
          "sensor_azimuth_deg": "sensor azimuth eta (deg)", "J1": "J1 (kg m^2)", "J2": "J2 (kg m^2)",
          "J3": "J3 (kg m^2)", "eps_max_deg": "eps_max (deg)", "k_psi": "k", "kappa": "kappa"}


def _edges(v: list[float]) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if len(a) == 1:
        return np.array([a[0] - 0.5, a[0] + 0.5])
    mid = (a[1:] + a[:-1]) / 2
    return np.concatenate([[2 * a[0] - mid[0]], mid, [2 * a[-1] - mid[-1]]])


def heat_maps(spec: SweepSpec, rows: list[dict[str, Any]], out: Path, x: str, y: str) -> Path:
    """One PNG: t_f median, p90 and convergence over x-y (grid) or a scatter (random design)."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4), layout="constrained")
    if spec.design == "grid":
        xs, ys, s = _slice(spec, x, y, rows)
        title_at = ", ".join(f"{k}={_fmt(v)}" for k, v in s["at"].items())
        for ax, (col, label) in zip(axes, PANELS, strict=True):
            z = np.full((len(ys), len(xs)), np.nan)
            for (vx, vy), r in s["cells"].items():
                z[ys.index(vy), xs.index(vx)] = r[col]
            cmap = plt.get_cmap("viridis").with_extremes(bad="0.85")
            lim = {"vmin": 0.0, "vmax": 1.0} if col == "converged" else {}
            m = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(z), cmap=cmap, shading="flat", **lim)
            if z.size <= 120:  # small grids: the numbers too
                for (i, j), v in np.ndenumerate(z):
                    if np.isfinite(v):
                        ax.text(xs[j], ys[i], f"{v:.2f}" if col == "converged" else f"{v:.0f}", ha="center",
                                va="center", fontsize=6, color="w" if (v < 0.5 if col == "converged" else
                                                                      v < np.nanmean(z)) else "k")
            fig.colorbar(m, ax=ax, label=label)
            if {x, y} == {"sensor_elevation_deg", "target_elevation_deg"}:
                lam = np.linspace(min(xs + ys), max(xs + ys), 200)
                bound = 90 - np.abs(lam)  # Eq. 11: |alpha| <= 90 deg - |lambda|
                px, py = (lam, bound) if x == "sensor_elevation_deg" else (bound, lam)
                ax.plot(px, py, "r-", lw=1.5, label="Eq. 11 boundary")
                ax.set_xlim(_edges(xs)[[0, -1]])
                ax.set_ylim(_edges(ys)[[0, -1]])
                ax.legend(loc="lower left", fontsize=7)
            ax.set_xlabel(LABELS.get(x, x))
            ax.set_ylabel(LABELS.get(y, y))
        fig.suptitle(f"{spec.name}: {spec.runs} runs per point" + (f"; slice {title_at}" if title_at else "")
                     + "; grey: infeasible (Eq. 11, no runs) or no converged run", fontsize=9)
    else:
        vx = [spec.points[r["point"]].values[x] for r in rows]
        vy = [spec.points[r["point"]].values[y] for r in rows]
        for ax, (col, label) in zip(axes, PANELS, strict=True):
            m = ax.scatter(vx, vy, c=[r[col] for r in rows], cmap="viridis", s=25)
            fig.colorbar(m, ax=ax, label=label)
            ax.set_xlabel(LABELS.get(x, x))
            ax.set_ylabel(LABELS.get(y, y))
        fig.suptitle(f"{spec.name}: random design, {len(rows)} points x {spec.runs} runs", fontsize=9)
    path = out / f"sweep_{spec.name}_{x}_{y}.png"
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=80, bbox_inches="tight"))
    plt.close(fig)
    return path
