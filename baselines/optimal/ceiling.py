"""The minimum-time bound beside every policy: t_f / t_opt start by start.

``python -m baselines.optimal --starts N --seed S --out DIR`` writes ``DIR/results.json`` with,
per start, the minimum time to rest (``t_opt_s``) and, where solved, the minimum time to meet
the paper's criterion (``t_criterion_s``). These are the best local optima IPOPT found from its
multistart (the analytic law's trajectory and three other guesses, both rest attitudes): an
upper bound on the true minimum time, not a proof of it (``python -m baselines.optimal.multistart``
measures how far from global it may be). A policy's t_f (the first step end
inside the criterion) below the best time known for its start is reported by :func:`ratios` as a
violation, to be investigated (a bug in the policy's evaluation, or an optimum every multistart
missed). The best known time is the bound's, or, for a shipped bound with a wide-multistart study
beside it (:data:`WIDE`), the faster of the two; t_f / bound stays against the shipped bound (the
published ratios), and a t_f between the two is reported, not an error.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.params import SpacecraftParams

__all__ = ["Bound", "load_bound", "ratios", "SHIPPED", "WIDE", "shipped_bound"]

FloatArray = NDArray[np.float64]
#: what a policy's t_f is compared with, best first: the time to meet the criterion, else to rest
BOUND_KEYS = ("t_criterion_s", "t_opt_s")


#: bounds shipped inside the package (``baselines/optimal/data/``, report beside each), by name: the
#: comparison's first 200 starts of seed 12345 (``python -m baselines.optimal --starts 200 --seed 12345``),
#: at the default wheel limit and at h_max = 1 N m s (``--max-wheel-momentum 1.0``)
SHIPPED = {"s12345_n200": "optimal_s12345_n200.json", "s12345_n200_hmax1": "optimal_s12345_n200_hmax1.json"}
#: per shipped bound, the wide multistart studies of some of its starts (``python -m baselines.optimal.multistart``
#: writes ``DIR/results.json``): the first 50 (``docs/results/bound_multistart``) and starts where a policy flew
#: faster than the bound (``docs/results/bound_multistart_extra``); where a faster optimum is known
WIDE = {"s12345_n200": ("wide_s12345_n50.json", "wide_s12345_extra.json")}


def shipped_bound(name: str = "s12345_n200") -> Path:
    """The file of a shipped bound, found through :mod:`importlib.resources` (so in any install, not
    only in a clone)."""
    from importlib.resources import files

    if name not in SHIPPED:
        raise KeyError(f"no shipped bound named {name!r}; shipped: {', '.join(SHIPPED)}")
    return Path(str(files("baselines.optimal") / "data" / SHIPPED[name]))


@dataclass(frozen=True)
class Bound:
    """Per-start bound (s, NaN where no successful solve) for the first ``len(t)`` starts."""

    t: FloatArray
    key: str  # which of BOUND_KEYS
    source: str  # the file and the command that made it
    #: per start, the fastest time known (s): ``t``, or the wide multistart's where that is faster
    best_known: FloatArray | None = None
    best_known_source: str | None = None  # the wide study's file and command, if one is used


def load_bound(path: Path | str, states: FloatArray, params: SpacecraftParams | None = None) -> Bound:
    """The bound for ``states`` (N, 9) from an optimal-results file, its folder, or a shipped name (:data:`SHIPPED`).

    Each record's start must equal ``states[index]`` exactly (same sampler and seed), and
    the file's spacecraft parameters (``meta["params"]``; files without it were solved
    with the defaults) must be ``params`` (default: the defaults); starts the file does
    not cover are NaN. A shipped name with a wide study (:data:`WIDE`) also fills
    :attr:`Bound.best_known`, checked the same way.
    """
    bound = _read(path, states, params)
    wide = WIDE.get(str(path))
    if wide is None:
        return bound
    from importlib.resources import files

    others = [_read(Path(str(files("baselines.optimal") / "data" / w)), states, params, key=bound.key,
                    shown=Path("baselines/optimal/data", w)) for w in wide]
    best = bound.t
    for other in others:
        best = np.fmin(best, other.t)
    return replace(bound, best_known=best, best_known_source="; ".join(o.source for o in others))


def _read(path: Path | str, states: FloatArray, params: SpacecraftParams | None, key: str | None = None,
          shown: Path | None = None) -> Bound:
    shipped = str(path) in SHIPPED
    p = shipped_bound(str(path)) if shipped else Path(path)
    if p.is_dir():
        p = p / "results.json"
    if not p.exists():
        raise FileNotFoundError(f"no optimal results at {p} (python -m baselines.optimal --out DIR writes "
                                "DIR/results.json)")
    data: dict[str, Any] = json.loads(p.read_text())
    records = data.get("starts")
    if not isinstance(records, list):
        raise ValueError(f"{p} is not an optimal-results file: no 'starts' list")
    want = (SpacecraftParams() if params is None else params).as_dict()
    made = SpacecraftParams.coerce(data.get("meta", {}).get("params")).as_dict()
    if made != want:
        diff = {k: (made[k], want[k]) for k in want if made[k] != want[k]}
        raise ValueError(f"{p} was solved for other spacecraft parameters than this comparison's "
                         f"(field: (file, comparison)) {diff}; made by {data.get('meta', {}).get('command', '?')!r}")
    if key is None:
        key = next((k for k in BOUND_KEYS if any(math.isfinite(_num(r.get(k))) for r in records)), BOUND_KEYS[-1])
    t = np.full(len(states), np.nan)
    for r in records:
        i = int(r["index"])
        if i >= len(states):
            continue
        x0 = np.asarray(r["x0"], dtype=np.float64)
        if not np.array_equal(x0, states[i]):
            raise ValueError(f"{p}: start {i} is not this comparison's start {i} (another seed or sampler); "
                             f"the file was made by {data.get('meta', {}).get('command', '?')!r}")
        t[i] = _num(r.get(key))
    if shown is None:
        try:
            shown = Path("baselines/optimal/data", p.name) if shipped else p.resolve().relative_to(Path.cwd())
        except ValueError:
            shown = p
    return Bound(t=t, key=key, source=f"{shown} ({data.get('meta', {}).get('command', '?')})")


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def ratios(t_f: FloatArray, bound: FloatArray, best_known: FloatArray | None = None) -> dict[str, Any]:
    """t_f / bound over the starts where both are finite: median, p10, p90, worst, and the violations;
    ``t_f_s`` and ``bound_s``: (median, p10, p90, max) of each over the same starts.

    A violation is a start with t_f below the fastest known time (``best_known``, default the
    bound; strictly, up to 1e-9 relative): the env reports t_f at step ends, which can only come
    after the continuous-time optimum, so no rounding allowance is needed. ``below_bound``: the
    starts with t_f below the bound but not below ``best_known`` (an optimum the bound's
    multistart missed and a wider one found), with ``best_known_ratio`` t_f / best_known there.
    """
    fastest = bound if best_known is None else np.fmin(bound, best_known)
    ok = np.isfinite(t_f) & np.isfinite(bound)
    r = t_f[ok] / bound[ok]
    bad = ok & (t_f < fastest * (1 - 1e-9))
    below = ok & ~bad & (t_f < bound * (1 - 1e-9))
    out: dict[str, Any] = {"starts": int(ok.sum()), "violations": [int(i) for i in np.flatnonzero(bad)],
                           "below_bound": [int(i) for i in np.flatnonzero(below)],
                           "best_known_ratio": [float(t_f[i] / fastest[i]) for i in np.flatnonzero(below)]}
    if len(r):
        out.update(median=float(np.median(r)), p10=float(np.percentile(r, 10)), p90=float(np.percentile(r, 90)),
                   worst=float(r.max()), t_f_s=_stats(t_f[ok]), bound_s=_stats(bound[ok]))
    else:
        out.update(median=math.nan, p10=math.nan, p90=math.nan, worst=math.nan, t_f_s=None, bound_s=None)
    return out


def _stats(x: FloatArray) -> list[float]:
    return [float(np.median(x)), float(np.percentile(x, 10)), float(np.percentile(x, 90)), float(x.max())]
