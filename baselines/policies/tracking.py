"""A policy that flies near the minimum-time bound: plan, track with re-planning, hand over to an LQR.

:class:`TrackingPolicy` acts through the env in ``action_mode="torque"`` from observations
alone (SB3-style ``predict``). At the first step of an episode it decodes the state
relative to the target frame F_I (an inertial frame: C_IB, w, h, H0 = |H| along o3, tau
in the o1-o3 plane; see the env's observation table), solves the minimum-time problem to
both rest attitudes (:func:`baselines.optimal.solve_min_time`) and keeps the faster plan.
Each env step it commands the plan's torque averaged over the step (the plan's switching
instants fall inside env steps; the averaged impulse is exact, the position error it
leaves is second order in the step), and compares the measured state with the plan's
prediction: when the attitude or rate deviation passes a threshold it re-plans from the
measured state, warm started from the rest of the current plan (shrinking horizon).
When the plan has run out, an LQR about the chosen rest attitude (paper Eq. 15, gains from
:func:`baselines.policies.lqr.lqr_design`) closes the remaining error.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines.optimal.solve import OptimalOptions, Solve, solve_min_time, solve_to_attitude
from baselines.policies.analytic import scenario_of
from baselines.policies.lqr import lqr_design
from ssap_env.attitude import dcm_from_quat, quat_error_angle, quat_from_dcm
from ssap_env.dynamics import propagate
from ssap_env.geometry import rest_attitudes
from ssap_env.layout import OBS, STATE, ObservationScales
from ssap_env.layout import decode_observation as layout_decode
from ssap_env.params import SpacecraftParams

_Q, _W, _H = STATE["attitude"], STATE["rates"], STATE["wheel_momentum"]  # slices of a state row

__all__ = ["TrackingOptions", "TrackingPolicy", "decode_observation", "plan_states", "average_torque"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TrackingOptions:
    """Settings of :class:`TrackingPolicy`.

    Attributes:
        plan: NLP options of the first plan (both rest attitudes).
        replan: NLP options of a re-plan (one rest attitude, warm started).
        replan_angle_deg: re-plan when the attitude deviates from the plan by more (deg, > 0).
        replan_rate_deg_s: re-plan when the rate deviates from the plan by more (deg/s, > 0).
        min_replan_horizon: no re-plan with less plan time left than this, s (>= 0); the LQR takes it.
        retry_period: when no plan converged, the analytic law flies and planning is retried after this, s (> 0).
    """

    plan: OptimalOptions = OptimalOptions(intervals=40, substeps=4, refine=False, multistart=0, criterion=False)
    replan: OptimalOptions = OptimalOptions(intervals=30, substeps=4, refine=False, multistart=0, criterion=False)
    replan_angle_deg: float = 0.02
    replan_rate_deg_s: float = 0.002
    min_replan_horizon: float = 3.0
    retry_period: float = 10.0

    def __post_init__(self) -> None:
        for name in ("replan_angle_deg", "replan_rate_deg_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        if not (math.isfinite(self.retry_period) and self.retry_period > 0):
            raise ValueError(f"retry_period must be a positive finite time in s, got {self.retry_period!r}")
        if not (math.isfinite(self.min_replan_horizon) and self.min_replan_horizon >= 0):
            raise ValueError(f"min_replan_horizon must be a finite time >= 0 s, got {self.min_replan_horizon!r}")


def decode_observation(obs: Any, nominal: SpacecraftParams, w_scale: float) -> dict[str, Any]:
    """State in the target frame F_I (taken as inertial), parameters, sensor axis and target, from one observation."""
    o = np.asarray(obs, dtype=np.float64).reshape(-1)
    if o.shape != (OBS.size,) or not np.all(np.isfinite(o)):
        raise ValueError(f"observation must be a finite vector of shape ({OBS.size},), got shape {o.shape}")
    scales = ObservationScales(w_scale, nominal.max_wheel_momentum, nominal.inertia, nominal.max_torque)
    d = layout_decode(o[None], scales)
    u, _, vt = np.linalg.svd(d.c_ib[0])
    c_ib = u @ vt  # nearest rotation: the observation is float32
    x = np.concatenate([quat_from_dcm(c_ib), d.rates[0], d.wheel_momentum[0]])
    params = nominal.replace(inertia=tuple(float(v) for v in d.inertia[0]), max_torque=float(d.max_torque[0]))
    sigma = d.sensor_axis[0] / np.linalg.norm(d.sensor_axis[0])
    tau_i = c_ib @ d.target[0]
    return {"x": x, "params": params, "sigma": sigma, "target": tau_i / np.linalg.norm(tau_i),
            "h0": float(d.residual_momentum[0])}


def average_torque(g: FloatArray, t_total: float, a: float, b: float) -> FloatArray:
    """Mean over [a, b] (s from the plan start) of the piecewise-constant torques g (N, 2) on [0, t_total]."""
    n = len(g)
    dt = t_total / n
    a, b = max(0.0, a), min(t_total, b)
    if b <= a:
        return np.zeros(2)
    k0, k1 = int(a // dt), min(n - 1, int(math.ceil(b / dt)) - 1)
    acc = np.zeros(2)
    for k in range(k0, k1 + 1):
        lo, hi = max(a, k * dt), min(b, (k + 1) * dt)
        if hi > lo:
            acc += g[k] * (hi - lo)
    return acc / (b - a)


def plan_states(x0: FloatArray, plan: Solve, params: SpacecraftParams, times: FloatArray) -> FloatArray:
    """States of the plan (exact piecewise-constant torques) at increasing ``times`` (s from the start)."""
    n = len(plan.g)
    dt = plan.t / n
    h = dt / plan.substeps
    breaks = np.union1d(np.arange(n + 1) * dt, np.clip(times, 0.0, plan.t))
    out = np.empty((len(times), 9))
    x = np.asarray(x0, dtype=np.float64).copy()
    t = 0.0
    row = params.as_row()
    j = 0
    for tb in breaks:
        while j < len(times) and times[j] <= t + 1e-12:
            out[j] = x
            j += 1
        if j == len(times):
            return out
        if tb > t + 1e-12:
            k = min(n - 1, int((t + 1e-12) // dt))
            x = propagate(x[None], plan.g[k][None], row, tb - t, mode="torque", integration_step=h)[0][0]
            t = float(tb)
    while j < len(times):
        out[j] = x
        j += 1
    return out


@dataclass
class _Plan:
    solve: Solve
    x0: FloatArray
    start: float
    rest: int


class TrackingPolicy:
    """Minimum-time plan tracked by re-planning, LQR at the end; SB3-style ``predict`` (one env).

    Args:
        env: the env (``action_mode="torque"``) whose observations it reads.
        options: :class:`TrackingOptions`.

    ``stats`` holds, per episode, the plan times, re-plans and solver wall time.
    """

    def __init__(self, env: Any, options: TrackingOptions | None = None) -> None:
        sc = scenario_of(env)
        if sc.action_mode != "torque":
            raise ValueError(f"TrackingPolicy needs action_mode='torque', the env has {sc.action_mode!r}")
        from baselines.montecarlo.law import ControllerParams
        from baselines.policies.analytic import AnalyticPolicy

        self.options = options or TrackingOptions()
        # flies when no plan converged (never seen on the paper's starts; kept so the policy always acts)
        self._fallback = AnalyticPolicy(env, ControllerParams(target_solution="nearest"))
        self.nominal: SpacecraftParams = sc.params
        self.w_scale = float(sc.w_scale)
        self.period = float(sc.control_period)
        self.reset()

    def reset(self) -> None:
        """Forget the plan (a new episode)."""
        self._plan: _Plan | None = None
        self._time = 0.0
        self._gain: tuple[FloatArray, Any, FloatArray, float] | None = None
        self._fallback_state: Any = None
        self._next_attempt = 0.0
        self.stats: dict[str, Any] = {"plan_t": [], "statuses": [], "replans": 0, "solver_wall_s": 0.0,
                                      "handover_time": math.nan, "fallback_steps": 0}

    def _first_plan(self, d: dict[str, Any]) -> None:
        start = time.perf_counter()
        mans = solve_min_time(d["x"], d["target"], d["sigma"], d["params"], self.options.plan)
        self.stats["solver_wall_s"] += time.perf_counter() - start
        self.stats["statuses"] += [s.status for m in mans for s in m.solves]
        ok = [m for m in mans if m.best is not None]
        self._geo = rest_attitudes(d["sigma"], [0.0, 0.0, d["h0"]], d["target"])
        if ok:
            best = min(ok, key=lambda m: m.t_opt)
            assert best.best is not None
            self._plan = _Plan(best.best, d["x"], self._time, best.rest)
            self.stats["plan_t"].append(best.t_opt)
            self._rest = best.rest
        else:
            errs = [float(quat_error_angle(d["x"][_Q], self._geo.quat[0, k])) for k in range(2)]
            self._rest = int(np.argmin(errs))

    def _replan(self, d: dict[str, Any], plan: _Plan) -> None:
        elapsed = self._time - plan.start
        n = self.options.replan.intervals
        remaining = plan.solve.t - elapsed
        grid = elapsed + np.linspace(0.0, remaining, n + 1)
        xs = plan_states(plan.x0, plan.solve, d["params"], grid)
        xs[0] = d["x"]
        g = np.stack([average_torque(plan.solve.g, plan.solve.t, grid[k], grid[k + 1]) for k in range(n)])
        start = time.perf_counter()
        man = solve_to_attitude(d["x"], self._geo.quat[0, plan.rest], d["params"], self.options.replan,
                                guesses=[("shifted", (remaining, xs, g))])
        self.stats["solver_wall_s"] += time.perf_counter() - start
        self.stats["statuses"] += [s.status for s in man.solves]
        self.stats["replans"] += 1
        if man.best is not None:
            self._plan = _Plan(man.best, d["x"], self._time, plan.rest)
            self.stats["plan_t"].append(self._time + man.best.t)

    def _lqr_torque(self, d: dict[str, Any]) -> FloatArray:
        k = self._rest
        if self._gain is None:
            h_f = self._geo.wheel_momentum[0, k]
            gain, model = lqr_design(d["params"].inertia, h_f, g_max=d["params"].max_torque)
            self._gain = (gain, model, h_f, float(self._geo.euler[0, k, 0]))
            self.stats["handover_time"] = self._time
        gain, model, h_f, psi_f = self._gain
        t_bi = dcm_from_quat(d["x"][_Q]).T
        psi = math.atan2(t_bi[2, 0], -t_bi[2, 1])
        e_psi = (psi - psi_f + math.pi) % (2 * math.pi) - math.pi
        wheel = model.wheel - 1
        e = np.concatenate([[e_psi], d["x"][_W], [d["x"][_H][wheel] - h_f[wheel]]])
        out: FloatArray = gain @ e  # g = -u, u = -K e
        return out

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[NDArray[np.float32], None]:
        """Action (2,) (or (1, 2) for a batch of one) in [-1, 1]: motor torque / g_max."""
        obs = np.asarray(observation, dtype=np.float64)
        batch = obs.ndim == 2
        if batch and obs.shape[0] != 1:
            raise ValueError(f"TrackingPolicy drives one env: observation must be (30,) or (1, 30), got {obs.shape}")
        if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
            self.reset()
        d = decode_observation(obs.reshape(-1), self.nominal, self.w_scale)
        if self._plan is None and self._gain is None and self._time >= self._next_attempt:
            self._first_plan(d)
            if self._plan is None:
                self._next_attempt = self._time + self.options.retry_period
        if self._plan is None and self._gain is None:
            self.stats["fallback_steps"] += 1
            self._time += self.period
            action, self._fallback_state = self._fallback.predict(obs, self._fallback_state)
            return action, None
        plan = self._plan
        g: FloatArray
        if plan is not None:
            elapsed = self._time - plan.start
            if elapsed >= plan.solve.t - 0.5 * self.period:
                self._plan = plan = None
            else:
                pred = plan_states(plan.x0, plan.solve, d["params"], np.array([elapsed]))[0]
                dev_att = math.degrees(float(quat_error_angle(d["x"][_Q], pred[_Q])))
                dev_rate = math.degrees(float(np.linalg.norm(d["x"][_W] - pred[_W])))
                if (plan.solve.t - elapsed > self.options.min_replan_horizon
                        and (dev_att > self.options.replan_angle_deg or dev_rate > self.options.replan_rate_deg_s)):
                    self._replan(d, plan)
                    plan = self._plan
                    assert plan is not None
                    elapsed = self._time - plan.start
        if plan is not None:
            g = average_torque(plan.solve.g, plan.solve.t, elapsed, elapsed + self.period)
        else:
            g = self._lqr_torque(d)
        self._time += self.period
        a = np.clip(g / d["params"].max_torque, -1.0, 1.0).astype(np.float32)
        return (a[None] if batch else a), None


def evaluate(episodes: int, seed: int, *, control_period: float = 0.1, time_limit: float = 1500.0,
             options: TrackingOptions | None = None, progress: Any = None) -> list[dict[str, Any]]:
    """Episodes from ``env.reset(seed=seed + i)`` (the starts of ``training.compare --seed``), torque mode.

    Per episode: success, t_f (s, NaN without success), the first plan's t_opt (s), re-plans,
    solver and episode wall time (s), final errors.
    """
    import gymnasium as gym

    import ssap_env  # noqa: F401  (registers the env ids)

    if episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    env = gym.make("UnderactuatedPointing-v0", action_mode="torque", control_period=control_period,
                   max_episode_steps=int(math.ceil(time_limit / control_period - 1e-9)))
    policy = TrackingPolicy(env, options)
    out = []
    for i in range(episodes):
        obs, info = env.reset(seed=seed + i)
        start = time.perf_counter()
        policy.reset()
        done = False
        while not done:
            action, _ = policy.predict(obs)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        ok = bool(info["is_success"])
        out.append({"index": i, "success": ok, "t_f_s": float(info["time"]) if ok else math.nan,
                    "t_plan_s": policy.stats["plan_t"][0] if policy.stats["plan_t"] else math.nan,
                    "replans": policy.stats["replans"], "handover_time_s": policy.stats["handover_time"],
                    "solver_wall_s": policy.stats["solver_wall_s"], "wall_s": time.perf_counter() - start,
                    "statuses": policy.stats["statuses"], "fallback_steps": policy.stats["fallback_steps"],
                    "final_attitude_error_deg": info["attitude_error_deg"],
                    "final_rate_deg_s": math.degrees(float(np.linalg.norm(info["rates"])))})
        if progress is not None:
            progress(1)
    env.close()
    return out


def main(argv: list[str] | None = None) -> int:
    """``python -m baselines.policies.tracking --episodes 50 --seed 12345 --out DIR``: JSON per episode, a summary."""
    import argparse
    import json
    import sys
    from pathlib import Path

    from tqdm import tqdm

    parser = argparse.ArgumentParser(prog="python -m baselines.policies.tracking", description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=12345)
    parser.add_argument("--control-period", type=float, default=0.1)
    parser.add_argument("--out", type=Path, default=Path("results/tracking"))
    args = parser.parse_args(argv)
    with tqdm(total=args.episodes, desc="episodes", file=sys.stderr) as bar:
        res = evaluate(args.episodes, args.seed, control_period=args.control_period, progress=bar.update)
    t_f = np.array([r["t_f_s"] for r in res])
    t_plan = np.array([r["t_plan_s"] for r in res])
    wall = np.array([r["wall_s"] for r in res])
    ok = np.isfinite(t_f)
    summary = {
        "command": "python -m baselines.policies.tracking " + " ".join(argv if argv is not None else sys.argv[1:]),
        "episodes": len(res), "success_rate": float(ok.mean()),
        "median_t_f_s": float(np.median(t_f[ok])) if ok.any() else math.nan,
        "median_t_plan_s": float(np.nanmedian(t_plan)),
        "median_ratio_t_f_over_t_plan": float(np.nanmedian(t_f / t_plan)),
        "max_ratio_t_f_over_t_plan": float(np.nanmax(t_f / t_plan)) if ok.any() else math.nan,
        "median_wall_s": float(np.median(wall)), "max_wall_s": float(np.max(wall)),
        "replans_median": float(np.median([r["replans"] for r in res])),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "tracking.json").write_text(json.dumps({"summary": summary, "episodes": res}, indent=1))
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
