"""Sweep specifications: the YAML file of ``python -m baselines.sweep``, validated into points.

A spec names parameters in one flat namespace (the fields of
:class:`ssap_env.params.SpacecraftParams` with the inertia as ``J1``, ``J2``, ``J3``, the
target geometry in degrees, the fields of :class:`baselines.montecarlo.law.ControllerParams`) and a
design over them::

    name: h0_gmax
    design: grid            # every combination (or: random, with `points: N`)
    runs: 200               # starts per point, the paper's distribution (Section 4.2)
    seed: 0
    chunk_runs: 250         # runs per task: changes the scheduling, never the results
    fixed: {sensor_elevation_deg: 20}
    parameters:
      residual_momentum: [0.425, 0.85, 1.275]           # a list
      max_torque: {linspace: [0.025, 0.075, 5]}         # or logspace / range (12 significant digits)
    plots: [[residual_momentum, max_torque]]

Points are numbered in the spec's order (a grid varies its last parameter fastest); the point
number keys the random draws, so reordering or extending the design changes them.
Optional: ``t_max`` (s, default 1500), ``common_starts: true`` (every point draws the same
uniforms, scaled by its own H0 and inertia: smoother maps), ``slice`` (values of the other
varied parameters for the 2-D heat maps; default their first values).
Random designs draw each parameter from ``{uniform: [lo, hi]}``, ``{loguniform: [lo, hi]}``
or ``{choice: [...]}``. Every point is built (the dataclasses validate it) before anything
runs, so a bad value fails at once with the point named; a point whose target violates
Eq. 11 (|alpha| <= 90 deg - |lambda|) is kept as *infeasible* (no runs), which draws the
feasibility boundary on lambda x alpha maps.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from baselines.montecarlo.law import ControllerParams
from ssap_env.params import SpacecraftParams
from ssap_env.scenario import PAPER_SENSOR_ELEVATION, PAPER_TARGET_ELEVATION

__all__ = ["SpecError", "SweepSpec", "Point", "PARAMETERS", "ALIASES", "load_spec", "parse_spec"]

#: runs per seed block: run r of point p draws from SeedSequence(seed, spawn_key=(0, p, r // SEED_BLOCK)).
#: A format constant (changing it changes every draw), unlike ``chunk_runs``.
SEED_BLOCK = 1000

_SPACECRAFT = tuple(f.name for f in fields(SpacecraftParams) if f.init and f.name != "inertia")
_CONTROLLER = tuple(f.name for f in fields(ControllerParams))
_GEOMETRY = ("sensor_elevation_deg", "target_elevation_deg", "sensor_azimuth_deg")
_INERTIA = ("J1", "J2", "J3")
#: every sweepable name and its group
PARAMETERS: dict[str, str] = {**{n: "spacecraft" for n in (*_INERTIA, *_SPACECRAFT)},
                              **{n: "geometry" for n in _GEOMETRY}, **{n: "controller" for n in _CONTROLLER}}
#: short names accepted in specs (outputs use the full names)
ALIASES = {"H0": "residual_momentum", "g_max": "max_torque", "h_max": "max_wheel_momentum", "Jw": "wheel_inertia",
           "tau_h": "wheel_time_constant", "dt": "integration_step", "lambda_deg": "sensor_elevation_deg",
           "alpha_deg": "target_elevation_deg", "eta_deg": "sensor_azimuth_deg", "eps_max": "eps_max_deg",
           "k": "k_psi"}
_TOP_KEYS = ("name", "design", "runs", "points", "seed", "t_max", "chunk_runs", "common_starts", "fixed",
             "parameters", "plots", "slice")
_DEFAULTS: dict[str, Any] = {
    **dict(zip(_INERTIA, SpacecraftParams().inertia, strict=True)),
    **{n: getattr(SpacecraftParams(), n) for n in _SPACECRAFT},
    **{n: getattr(ControllerParams(), n) for n in _CONTROLLER},
    "sensor_elevation_deg": math.degrees(PAPER_SENSOR_ELEVATION), "target_elevation_deg":
        math.degrees(PAPER_TARGET_ELEVATION), "sensor_azimuth_deg": 0.0,
}


class SpecError(ValueError):
    """A sweep spec that cannot run; the message names the key and what is allowed."""


def _suggest(name: str, allowed: list[str] | tuple[str, ...]) -> str:
    close = difflib.get_close_matches(name, list(allowed), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _canonical(name: Any, where: str) -> str:
    if not isinstance(name, str):
        raise SpecError(f"{where}: parameter names are strings, got {name!r}")
    canonical: str = ALIASES.get(name, name)
    if canonical not in PARAMETERS:
        allowed = sorted(PARAMETERS) + sorted(ALIASES)
        raise SpecError(f"{where}: unknown parameter {canonical!r}{_suggest(canonical, allowed)} "
                        f"(allowed: {', '.join(sorted(PARAMETERS))}; aliases: {', '.join(sorted(ALIASES))})")
    return canonical


def radians_exact(name: str, deg: float) -> float:
    """Degrees to rad; the paper's defaults map back to the exact constants (pi/9, pi/6)."""
    if name == "sensor_elevation_deg" and deg == _DEFAULTS[name]:
        return PAPER_SENSOR_ELEVATION
    if name == "target_elevation_deg" and deg == _DEFAULTS[name]:
        return PAPER_TARGET_ELEVATION
    return math.radians(deg)


@dataclass(frozen=True)
class Point:
    """One design point: its index, all parameter values and the objects built from them."""

    index: int
    values: dict[str, Any]
    spacecraft: SpacecraftParams
    controller: ControllerParams
    sensor_elevation: float  # lambda, rad
    target_elevation: float  # alpha, rad
    sensor_azimuth: float  # eta, rad
    feasible: bool  # Eq. 11

    def label(self, names: list[str]) -> str:
        return ", ".join(f"{n}={self.values[n]!r}" for n in names)


@dataclass(frozen=True)
class SweepSpec:
    """A validated spec: the design's points and the run settings."""

    name: str
    design: str
    runs: int
    seed: int
    t_max: float
    chunk_runs: int
    common_starts: bool
    varied: list[str]
    points: list[Point]
    plots: list[tuple[str, str]]
    slice_at: dict[str, Any]
    source: dict[str, Any]

    def settings(self) -> tuple[int, float, bool]:
        """(seed, t_max, common_starts): what a task needs besides its point."""
        return self.seed, self.t_max, self.common_starts

    def fingerprint(self) -> str:
        """sha256 of what determines the results (not chunk_runs, plots or the name)."""
        core = {"runs": self.runs, "seed": self.seed, "t_max": self.t_max, "common_starts": self.common_starts,
                "seed_block": SEED_BLOCK, "points": [p.values for p in self.points]}
        return hashlib.sha256(json.dumps(core, sort_keys=True, default=str).encode()).hexdigest()


def _number_list(name: str, value: Any) -> list[Any]:
    """Grid values of one parameter: a list, a scalar, or {linspace|logspace|range: [a, b, n|step]}."""
    if isinstance(value, dict):
        if len(value) != 1:
            raise SpecError(f"parameters.{name}: give one of linspace, logspace, range; got {sorted(value)}")
        kind, args = next(iter(value.items()))
        if kind not in ("linspace", "logspace", "range"):
            raise SpecError(f"parameters.{name}: unknown form {kind!r}{_suggest(str(kind), ['linspace', 'logspace'])}"
                            " (allowed: a list, linspace: [a, b, n], logspace: [a, b, n] (values, not exponents), "
                            "range: [a, b, step])")
        if not (isinstance(args, list) and len(args) == 3 and all(_is_real(a) for a in args)):
            raise SpecError(f"parameters.{name}.{kind}: three numbers [a, b, n|step], got {args!r}")
        a, b, c = (float(x) for x in args)
        if kind == "range":
            if c <= 0:
                raise SpecError(f"parameters.{name}.range: step must be > 0, got {c:g}")
            out = list(np.arange(a, b + 0.5 * c, c))
        else:
            if c != int(c) or c < 1:
                raise SpecError(f"parameters.{name}.{kind}: n must be a positive integer, got {args[2]!r}")
            if kind == "logspace" and (a <= 0 or b <= 0):
                raise SpecError(f"parameters.{name}.logspace: end points must be > 0, got {a:g}, {b:g}")
            out = list(np.linspace(a, b, int(c)) if kind == "linspace" else np.geomspace(a, b, int(c)))
        # 12 significant digits: linspace(0.425, 1.275, 5) gives 0.85, not 0.8499999999999999
        return [float(f"{x:.12g}") for x in out]
    values = value if isinstance(value, list) else [value]
    for v in values:
        if not (_is_real(v) or isinstance(v, (str, bool))):
            raise SpecError(f"parameters.{name}: values must be numbers (or strings / booleans for "
                            f"target_solution, wrap_errors), got {v!r}")
    return list(values)


def _is_real(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _random_design(params: dict[str, Any], n: int, seed: int) -> list[dict[str, Any]]:
    """n points, each parameter drawn independently (uniform, loguniform, choice), in spec order."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,)))
    laws: list[tuple[str, str, list[Any]]] = []
    for name, law in params.items():
        if not (isinstance(law, dict) and len(law) == 1):
            raise SpecError(f"parameters.{name}: a random design needs {{uniform: [lo, hi]}}, {{loguniform: "
                            f"[lo, hi]}} or {{choice: [...]}}, got {law!r}")
        kind, args = next(iter(law.items()))
        if kind not in ("uniform", "loguniform", "choice"):
            raise SpecError(f"parameters.{name}: unknown law {kind!r}{_suggest(str(kind), ['uniform', 'loguniform'])}"
                            " (allowed: uniform, loguniform, choice)")
        if not isinstance(args, list) or not args:
            raise SpecError(f"parameters.{name}.{kind}: a non-empty list, got {args!r}")
        if kind != "choice" and not (len(args) == 2 and all(_is_real(a) for a in args) and args[0] < args[1]):
            raise SpecError(f"parameters.{name}.{kind}: [lo, hi] with lo < hi, got {args!r}")
        if kind == "loguniform" and args[0] <= 0:
            raise SpecError(f"parameters.{name}.loguniform: lo must be > 0, got {args[0]!r}")
        laws.append((name, kind, args))
    out = []
    for _ in range(n):
        row: dict[str, Any] = {}
        for name, kind, args in laws:
            u = rng.random()
            if kind == "uniform":
                row[name] = float(args[0] + u * (args[1] - args[0]))
            elif kind == "loguniform":
                row[name] = float(math.exp(math.log(args[0]) + u * (math.log(args[1]) - math.log(args[0]))))
            else:
                row[name] = args[min(int(u * len(args)), len(args) - 1)]
        out.append(row)
    return out


def build_point(index: int, values: dict[str, Any], varied: list[str]) -> Point:
    """Construct the dataclasses of one point; their errors are re-raised naming the point."""
    where = f"{'grid' if varied else 'design'} point {index} ({', '.join(f'{n}={values[n]!r}' for n in varied)})"
    try:
        sc = SpacecraftParams(inertia=(values["J1"], values["J2"], values["J3"]),
                              **{n: values[n] for n in _SPACECRAFT})
        ctrl = ControllerParams(**{n: values[n] for n in _CONTROLLER})
    except (TypeError, ValueError) as e:
        raise SpecError(f"{where}: {e}") from e
    geo = {}
    for n in _GEOMETRY:
        v = values[n]
        if not _is_real(v):
            raise SpecError(f"{where}: {n} must be a finite number of degrees, got {v!r}")
        geo[n] = radians_exact(n, float(v))
    lam, alpha = geo["sensor_elevation_deg"], geo["target_elevation_deg"]
    if abs(values["sensor_elevation_deg"]) > 90 or abs(values["target_elevation_deg"]) > 90:
        raise SpecError(f"{where}: sensor_elevation_deg and target_elevation_deg must be in [-90, 90], got "
                        f"{values['sensor_elevation_deg']!r}, {values['target_elevation_deg']!r}")
    from ssap_env.geometry import FEASIBILITY_TOL

    feasible = bool(math.pi / 2 - abs(lam) - abs(alpha) >= -FEASIBILITY_TOL)
    return Point(index, values, sc, ctrl, lam, alpha, geo["sensor_azimuth_deg"], feasible)


def _int_key(raw: dict[str, Any], key: str, default: int | None, low: int) -> int:
    v = raw.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise SpecError(f"{key} must be an integer >= {low}, got {v!r}")
    return v


def parse_spec(raw: Any, source: str = "spec") -> SweepSpec:
    """Validate a spec mapping (as read from YAML) and build all its points."""
    if not isinstance(raw, dict):
        raise SpecError(f"{source}: a sweep spec is a mapping of {', '.join(_TOP_KEYS)}, got {type(raw).__name__}")
    for key in raw:
        if key not in _TOP_KEYS:
            raise SpecError(f"{source}: unknown key {key!r}{_suggest(str(key), _TOP_KEYS)} "
                            f"(allowed: {', '.join(_TOP_KEYS)})")
    design = raw.get("design", "grid")
    if design not in ("grid", "random"):
        raise SpecError(f"design must be 'grid' or 'random', got {design!r}")
    runs = _int_key(raw, "runs", None, 1)
    seed = _int_key(raw, "seed", 0, 0)
    chunk_runs = _int_key(raw, "chunk_runs", 500, 1)
    t_max = raw.get("t_max", 1500.0)
    if not (_is_real(t_max) and t_max > 0):
        raise SpecError(f"t_max must be a positive time in s, got {t_max!r}")
    fixed_raw = raw.get("fixed") or {}
    params_raw = raw.get("parameters")
    if not isinstance(fixed_raw, dict):
        raise SpecError(f"fixed must be a mapping of parameter: value, got {fixed_raw!r}")
    if not isinstance(params_raw, dict) or not params_raw:
        raise SpecError("parameters: the design is empty (give at least one parameter and its values)")
    fixed = {_canonical(k, "fixed"): v for k, v in fixed_raw.items()}
    params = {_canonical(k, "parameters"): v for k, v in params_raw.items()}
    both = sorted(set(fixed) & set(params))
    if both:
        raise SpecError(f"{', '.join(both)}: given both in fixed and in parameters")
    base = {**_DEFAULTS, **fixed}
    varied = list(params)
    if design == "grid":
        if "points" in raw:
            raise SpecError("points: only for design: random (a grid has every combination of the values)")
        axes = {n: _number_list(n, v) for n, v in params.items()}
        empty = [n for n, v in axes.items() if not v]
        if empty:
            raise SpecError(f"parameters.{empty[0]}: empty list of values: the grid has no points")
        rows = [dict(zip(axes, combo, strict=True)) for combo in itertools.product(*axes.values())]
    else:
        rows = _random_design(params, _int_key(raw, "points", None, 1), seed)
    points = [build_point(i, {**base, **row}, varied) for i, row in enumerate(rows)]
    plots = []
    for pair in raw.get("plots") or []:
        if not (isinstance(pair, list) and len(pair) == 2):
            raise SpecError(f"plots: each entry is [x, y] (two parameter names), got {pair!r}")
        x, y = (_canonical(n, "plots") for n in pair)
        for n in (x, y):
            if n not in varied:
                raise SpecError(f"plots: {n!r} is not varied by the design (varied: {', '.join(varied)})")
        plots.append((x, y))
    slice_raw = raw.get("slice") or {}
    if not isinstance(slice_raw, dict):
        raise SpecError(f"slice must be a mapping of parameter: value, got {slice_raw!r}")
    slice_at = {_canonical(k, "slice"): v for k, v in slice_raw.items()}
    common = raw.get("common_starts", False)
    if not isinstance(common, bool):
        raise SpecError(f"common_starts must be true or false, got {common!r}")
    name = str(raw.get("name", Path(source).stem))
    return SweepSpec(name, design, runs, seed, float(t_max), chunk_runs, common, varied, points, plots, slice_at, raw)


def load_spec(path: Path | str) -> SweepSpec:
    """Read and validate a YAML spec file."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except OSError as e:
        raise SpecError(f"cannot read sweep spec {path}: {e}") from e
    except yaml.YAMLError as e:
        raise SpecError(f"{path}: not valid YAML: {e}") from e
    return parse_spec(raw, str(path))
