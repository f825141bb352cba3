"""Monte Carlo campaigns of the analytic controller (paper Section 4.2, Table 1).

A campaign draws ``runs`` initial states from the paper's distribution with one seeded
generator (so the starts do not depend on how the work is split), runs the
continuous-time closed loop of :mod:`baselines.montecarlo.closed_loop` in chunks (progress bar;
each finished chunk is saved at once, so ``resume=True`` picks up an interrupted
campaign and gives the same final table) and returns per-run results.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines.montecarlo.closed_loop import CampaignResult, run_closed_loop
from baselines.montecarlo.law import ControllerParams
from ssap_env.files import atomic_write
from ssap_env.geometry import Geometry, rest_attitudes, sensor_axis
from ssap_env.initial_states import paper_states
from ssap_env.layout import STATE
from ssap_env.params import SpacecraftParams
from ssap_env.scenario import DEFAULT_TIME_LIMIT, PAPER_SENSOR_ELEVATION, PAPER_TARGET_ELEVATION

__all__ = ["CASES", "PAPER_TABLE1", "Case", "paper_problem", "run_campaign", "statistics", "save_npz"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Case:
    """One Table 1 campaign: residual momentum H0 (N m s) and torque limit g_max (N m)."""

    name: str
    label: str
    residual_momentum: float
    max_torque: float

    def params(self) -> SpacecraftParams:
        return SpacecraftParams(residual_momentum=self.residual_momentum, max_torque=self.max_torque)


CASES: dict[str, Case] = {
    "nominal": Case("nominal", "nominal", 0.85, 0.05),
    "h0_minus": Case("h0_minus", "H0 -50%", 0.425, 0.05),
    "h0_plus": Case("h0_plus", "H0 +50%", 1.275, 0.05),
    "gmax_minus": Case("gmax_minus", "g_max -50%", 0.85, 0.025),
    "gmax_plus": Case("gmax_plus", "g_max +50%", 0.85, 0.075),
}

#: Table 1 of the paper: mean, std, p10, p50, p90 of t_f in s.
PAPER_TABLE1: dict[str, dict[str, float]] = {
    "nominal": {"mean": 262, "std": 68.4, "p10": 178, "p50": 257, "p90": 358},
    "h0_minus": {"mean": 298, "std": 75.9, "p10": 198, "p50": 299, "p90": 395},
    "h0_plus": {"mean": 264, "std": 74.2, "p10": 172, "p50": 257, "p90": 368},
    "gmax_minus": {"mean": 438, "std": 151.3, "p10": 236, "p50": 434, "p90": 646},
    "gmax_plus": {"mean": 210, "std": 49.4, "p10": 148, "p50": 207, "p90": 278},
}
PAPER_WORST_NOMINAL = 467.0  # s, Fig. 11


def paper_problem(residual_momentum: float, target_elevation: float = PAPER_TARGET_ELEVATION,
                  sensor_elevation: float = PAPER_SENSOR_ELEVATION) -> Geometry:
    """Geometry of the paper's pointing problem (H along N3, tau in the N1-N3 plane)."""
    alpha = target_elevation
    return rest_attitudes(sensor_axis(sensor_elevation), [0.0, 0.0, residual_momentum],
                          [math.cos(alpha), 0.0, math.sin(alpha)])


def _solution_index(controller: ControllerParams, geo: Geometry, x0: FloatArray) -> NDArray[np.int64]:
    if controller.target_solution == "first":
        return np.zeros(len(x0), dtype=np.int64)
    if controller.target_solution == "second":
        return np.ones(len(x0), dtype=np.int64)
    from ssap_env.attitude import quat_error_angle

    errs = np.stack([quat_error_angle(x0[:, STATE["attitude"]], geo.quat[0, k]) for k in range(2)], axis=1)
    return np.asarray(np.argmin(errs, axis=1), dtype=np.int64)


def run_states(x0: FloatArray, params: SpacecraftParams, geo: Geometry, controller: ControllerParams, *,
               t_max: float, chunks: int | None = None, math_lib: str = "libm") -> CampaignResult:
    """Closed-loop runs from given states toward the geometry's rest attitude (``math_lib``: see run_closed_loop)."""
    n = len(x0)
    k = _solution_index(controller, geo, x0)
    euler = geo.euler[0][k][:, [0, 2]]
    quat = geo.quat[0][k]
    return run_closed_loop(x0, params.as_row(), np.broadcast_to(geo.c_in[0], (n, 3, 3)), euler, quat,
                           controller, t_max=t_max, chunks=chunks, math_lib=math_lib)


def save_npz(path: Path | str, **arrays: Any) -> None:
    """Write an NPZ file atomically (:func:`ssap_env.files.atomic_write`): never a half-written file."""
    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:  # a file object: np.savez would append .npz to a name
            np.savez(f, **arrays)

    atomic_write(path, write)


def run_campaign(case: Case, runs: int, *, seed: int = 0, controller: ControllerParams | None = None,
                 t_max: float = DEFAULT_TIME_LIMIT, chunk_runs: int = 500, work_dir: Path | None = None,
                 resume: bool = False, progress: Callable[[int], None] | None = None,
                 chunks: int | None = None, math_lib: str = "libm") -> dict[str, FloatArray]:
    """All runs of one campaign; per-run arrays (see :class:`CampaignResult`) plus ``x0``.

    ``math_lib="simd"`` runs the opt-in vectorized loop (see
    :func:`baselines.montecarlo.closed_loop.run_closed_loop`); its saved chunks are named apart.

    With ``work_dir``, each chunk of ``chunk_runs`` is saved there as it finishes, and
    ``resume`` loads the chunks already present (checked against the same seed and runs).
    """
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise ValueError(f"runs must be a positive integer, got {runs!r}")
    if chunk_runs < 1:
        raise ValueError(f"chunk_runs must be a positive integer, got {chunk_runs!r}")
    controller = controller or ControllerParams()
    params = case.params()
    x0 = paper_states(np.random.default_rng(seed), runs, params.inertia, params.residual_momentum)
    geo = paper_problem(params.residual_momentum)
    parts: list[dict[str, FloatArray]] = []
    for start in range(0, runs, chunk_runs):
        stop = min(runs, start + chunk_runs)
        tag = "" if math_lib == "libm" else f"_{math_lib}"
        path = None if work_dir is None else Path(work_dir) / f"{case.name}_s{seed}_n{runs}_{start:06d}{tag}.npz"
        if resume and path is not None and path.exists():
            with np.load(path) as f:
                part = {k: f[k] for k in f.files}
            if not np.array_equal(part["x0"], x0[start:stop]):
                raise ValueError(f"{path} does not belong to this campaign (different starts); remove it")
        else:
            r = run_states(x0[start:stop], params, geo, controller, t_max=t_max, chunks=chunks, math_lib=math_lib)
            part = {"x0": x0[start:stop], "t_f": r.t_f, "initial_attitude_error": r.initial_attitude_error,
                    "final_attitude_error": r.final_attitude_error, "final_rate": r.final_rate,
                    "max_wheel_momentum": r.max_wheel_momentum, "torque_limited_time": r.torque_limited_time}
            if path is not None:
                save_npz(path, **part)
        parts.append(part)
        if progress is not None:
            progress(stop - start)
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def statistics(t_f: FloatArray) -> dict[str, float]:
    """mean, std, p10, p50, p90, worst of t_f over converged runs, and the convergence rate."""
    ok = np.isfinite(t_f)
    t = t_f[ok]
    if len(t) == 0:
        return {"mean": math.nan, "std": math.nan, "p10": math.nan, "p50": math.nan, "p90": math.nan,
                "worst": math.nan, "converged": 0.0, "runs": float(len(t_f))}
    p10, p50, p90 = np.percentile(t, [10, 50, 90])
    return {"mean": float(t.mean()), "std": float(t.std()), "p10": float(p10), "p50": float(p50),
            "p90": float(p90), "worst": float(t.max()), "converged": float(ok.mean()), "runs": float(len(t_f))}
