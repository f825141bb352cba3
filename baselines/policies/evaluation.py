"""Run any policy with SB3's ``predict`` through the native vector env from given starts.

Used for the analytic policy at several control periods (``python -m baselines.montecarlo.paper``)
and for the agent comparison (``python -m training.compare``): every policy sees the
same explicit initial states, each copy runs one episode, and per-run figures and
per-step error traces are returned.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.layout import STATE
from ssap_env.scenario import DEFAULT_CONTROL_PERIOD, DEFAULT_TIME_LIMIT
from ssap_env.vector_env import UnderactuatedPointingVectorEnv

_Q, _W, _H = STATE["attitude"], STATE["rates"], STATE["wheel_momentum"]  # slices of a state row

__all__ = ["rollout_from_states", "FINAL_ACTION_S"]

FloatArray = NDArray[np.float64]
#: the stretch at each episode's end over which ``final_action_abs`` averages |action|, s
FINAL_ACTION_S = 60.0


def rollout_from_states(policy_factory: Callable[[UnderactuatedPointingVectorEnv], Any], x0: FloatArray, *,
                        targets: FloatArray | None = None, env_kwargs: dict[str, Any] | None = None,
                        time_limit: float = DEFAULT_TIME_LIMIT, batch: int = 1000, seed: int = 0,
                        progress: Callable[[int], None] | None = None,
                        criteria: Sequence[tuple[float, float]] = ()) -> dict[str, FloatArray]:
    """One episode per initial state (rows of ``x0``), in batches of ``batch`` copies.

    ``targets`` (N, 3) gives each run its inertial target (default: the env's). Copy
    ``i`` is seeded with ``seed + i``, as ``env.reset(seed=seed + i)`` of a single env
    would be, so randomized parameters are drawn alike. ``criteria``: success tests
    (attitude error deg, rate deg/s) checked at every step whatever the env's own
    success keywords (which end the episode).

    Returns per-run arrays: ``t_f`` (s, NaN if the paper's criterion was not met),
    ``final_attitude_error`` and ``final_pointing_error`` (rad), ``effort_abs`` and
    ``effort_sq`` (integrals of |g| and |g|^2, N m s and N^2 m^2 s), ``peak_wheel_momentum``
    (N m s), ``torque_limited_fraction``, ``final_action_abs`` (runs, 2: the mean |action| per wheel
    over the episode's last :data:`FINAL_ACTION_S` s, in the env's action units); and per-step traces
    ``attitude_error``, ``pointing_error`` and ``rate`` (rad, rad/s; NaN after the episode ended), shape
    (runs, steps + 1); ``t_reached`` (runs, len(criteria)): the first time each
    criterion held (s, 0 for the start, NaN if never), tested in float64 as the env
    tests its own.
    """
    kwargs = dict(env_kwargs or {})
    period = float(kwargs.get("control_period", DEFAULT_CONTROL_PERIOD))
    steps = int(np.ceil(time_limit / period - 1e-9))
    n = len(x0)
    out: dict[str, FloatArray] = {
        "t_f": np.full(n, np.nan), "final_attitude_error": np.zeros(n), "final_pointing_error": np.zeros(n),
        "effort_abs": np.zeros(n), "effort_sq": np.zeros(n), "peak_wheel_momentum": np.zeros(n),
        "torque_limited_fraction": np.zeros(n), "attitude_error": np.full((n, steps + 1), np.nan, np.float32),
        "rate": np.full((n, steps + 1), np.nan, np.float32),
        "pointing_error": np.full((n, steps + 1), np.nan, np.float32),
        "t_reached": np.full((n, len(criteria)), np.nan), "final_action_abs": np.zeros((n, 2)),
    }
    window = max(1, int(round(FINAL_ACTION_S / period)))
    limits = np.radians(np.asarray(criteria, dtype=np.float64).reshape(-1, 2))  # (criteria, [angle, rate])

    for lo in range(0, n, batch):
        hi = min(n, lo + batch)
        m = hi - lo
        venv = UnderactuatedPointingVectorEnv(m, max_episode_steps=steps, **kwargs)
        policy = policy_factory(venv)
        xs = x0[lo:hi]
        options = {"attitude": xs[:, _Q], "rates": xs[:, _W], "wheel_momentum": xs[:, _H]}
        if targets is not None:
            options["target"] = np.asarray(targets, dtype=np.float64)[lo:hi]
        obs, info = venv.reset(seed=seed + lo, options=options)
        active = np.ones(m, dtype=bool)
        starts = np.ones(m, dtype=bool)
        state = None
        sl = slice(lo, hi)
        out["attitude_error"][sl, 0] = np.radians(info["attitude_error_deg"])
        out["rate"][sl, 0] = np.linalg.norm(venv.states[:, _W], axis=1)
        out["pointing_error"][sl, 0] = np.radians(info["pointing_error_deg"])
        _reached(out["t_reached"][sl], np.radians(info["attitude_error_deg"]),
                 np.linalg.norm(venv.states[:, _W], axis=1), limits, 0.0)
        peak = np.abs(xs[:, _H]).max(axis=1)
        limited = np.zeros(m)
        recent = np.zeros((window, m, 2))  # |action| of the last `window` steps, a ring indexed by k % window
        for k in range(steps):
            actions, state = policy.predict(obs, state=state, episode_start=starts, deterministic=True)
            starts = np.zeros(m, dtype=bool)
            recent[k % window] = np.abs(np.asarray(actions, dtype=np.float64).reshape(m, 2))
            obs, _, term, trunc, info = venv.step(actions)
            idx = np.flatnonzero(active)
            effort = info["effort_abs"]
            out["effort_abs"][lo + idx] += effort[idx, 0] + effort[idx, 1]
            out["effort_sq"][lo + idx] += info["effort_sq"][idx]
            limited[idx] += info["torque_limited"][idx]
            peak[idx] = np.maximum(peak[idx], np.abs(venv.states[idx, 7:9]).max(axis=1))
            att, rate, pointing = info["attitude_error"], info["rate_norm"], info["pointing_error"]
            out["attitude_error"][lo + idx, k + 1] = att[idx]
            out["rate"][lo + idx, k + 1] = rate[idx]
            out["pointing_error"][lo + idx, k + 1] = pointing[idx]
            t_reached = out["t_reached"][lo + idx]
            _reached(t_reached, att[idx], rate[idx], limits, (k + 1) * period)
            out["t_reached"][lo + idx] = t_reached
            ended = active & (term | trunc)
            for i in np.flatnonzero(ended):
                if term[i]:
                    out["t_f"][lo + i] = (k + 1) * period
                out["final_attitude_error"][lo + i] = att[i]
                out["final_pointing_error"][lo + i] = pointing[i]
                out["torque_limited_fraction"][lo + i] = limited[i] / (k + 1)
                out["final_action_abs"][lo + i] = recent[:min(k + 1, window), i].mean(axis=0)
            active &= ~ended
            if progress is not None and ended.any():
                progress(int(ended.sum()))
            if not active.any():
                break
        out["peak_wheel_momentum"][sl] = peak
        venv.close()
    return out


def _reached(t_reached: FloatArray, attitude_error: FloatArray, rate: FloatArray, limits: FloatArray,
             t: float) -> None:
    """Set ``t`` in ``t_reached`` (rows, criteria) where a criterion first holds (strict, as the env's test)."""
    ok = (attitude_error[:, None] < limits[:, 0]) & (rate[:, None] < limits[:, 1]) & np.isnan(t_reached)
    t_reached[ok] = t
