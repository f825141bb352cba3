"""Minimum-time maneuvers to rest at a target (the benchmark's ceiling), and their replay in the env.

:func:`solve_to_attitude` finds the fastest piecewise-constant motor-torque history
(|g_i| <= g_max, |h_i| <= h_max, free final time) that brings a state to rest at a
given attitude, with the env's exact dynamics and RK4 (:mod:`baselines.optimal.nlp`,
CasADi + IPOPT, direct multiple shooting). :func:`solve_min_time` does it for both
rest attitudes of an admissible target (paper Eq. 13), warm started from the analytic
law's trajectory (a second, interpolated guess if that fails), refines the control grid
(N -> 2 N) and keeps the faster rest attitude. Only IPOPT's ``Solve_Succeeded`` counts as
a bound. :func:`replay` flies the controls in the env's own physics
(:func:`ssap_env.dynamics.propagate`) and :func:`close_with_lqr` finishes the last
fraction of a degree with an LQR when the replay alone misses the paper's criterion.

``python -m baselines.optimal --starts 200 --seed 12345 --out results/optimal`` solves
the starts of ``training.compare --seed 12345`` (``env.reset(seed=seed + i)`` of the
default env) start by start; see :mod:`baselines.optimal.cli`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines.montecarlo.campaigns import run_states
from baselines.montecarlo.closed_loop import simulate_history
from baselines.montecarlo.law import ControllerParams
from baselines.optimal.nlp import STATE_SIZE, T_REF, W_REF, NLPKey, build_nlp
from ssap_env.attitude import quat_error_angle
from ssap_env.dynamics import propagate, total_momentum_inertial
from ssap_env.geometry import Geometry, rest_attitudes
from ssap_env.layout import STATE
from ssap_env.params import SpacecraftParams

_Q, _W, _H = STATE["attitude"], STATE["rates"], STATE["wheel_momentum"]  # slices of a state row

__all__ = ["OptimalOptions", "Solve", "Maneuver", "solve_to_attitude", "solve_min_time", "replay",
           "criterion_errors", "close_with_lqr", "analytic_guess", "interpolated_guess", "PAPER_ANGLE_DEG",
           "PAPER_RATE_DEG_S"]

FloatArray = NDArray[np.float64]
PAPER_ANGLE_DEG = 0.1
PAPER_RATE_DEG_S = 0.01
SUCCEEDED = "Solve_Succeeded"


@dataclass(frozen=True)
class OptimalOptions:
    """Discretization and solver settings.

    Attributes:
        intervals: number N of piecewise-constant control intervals (>= 4).
        substeps: RK4 steps per interval (>= 1); the env replays with the same step.
        refine: also solve on 2 N intervals (substeps halved when even, so the RK4 step
            is unchanged), warm started from the N solution; the 2 N time is the bound.
        wheel2: allow wheel 2; False fixes g2 = 0 (only wheel 1).
        tol: IPOPT tol and constr_viol_tol (scaled variables).
        max_iter: IPOPT iteration limit per solve.
        max_cpu_time: IPOPT time limit per solve, s.
        multistart: random guesses (:func:`random_guess`) tried after the analytic warm start
            and the interpolated guess; the fastest converged solve wins (>= 0).
        print_level: IPOPT print level (0 silent).
        criterion: also solve for the minimum time to the paper's criterion set (within
            ``criterion_margin`` x (0.1 deg, 0.01 deg/s) of rest), warm started from the exact solve.
        criterion_margin: fraction of the paper's thresholds the criterion solve aims at, in (0, 1]
            (below 1 so that a replay with another RK4 step stays inside).
    """

    intervals: int = 40
    substeps: int = 4
    refine: bool = True
    wheel2: bool = True
    tol: float = 1e-8
    max_iter: int = 1500
    max_cpu_time: float = 300.0
    multistart: int = 2
    print_level: int = 0
    criterion: bool = True
    criterion_margin: float = 0.95

    def __post_init__(self) -> None:
        for name, low in (("intervals", 4), ("substeps", 1), ("max_iter", 1), ("print_level", 0), ("multistart", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
        if not (isinstance(self.tol, float) and 0 < self.tol < 1e-2):
            raise ValueError(f"tol must be a float in (0, 1e-2), got {self.tol!r}")
        if not (isinstance(self.criterion_margin, float) and 0 < self.criterion_margin <= 1):
            raise ValueError(f"criterion_margin must be a float in (0, 1], got {self.criterion_margin!r}")
        if not (self.max_cpu_time > 0 and math.isfinite(self.max_cpu_time)):
            raise ValueError(f"max_cpu_time must be a positive finite time in s, got {self.max_cpu_time!r}")

    def key(self, params: SpacecraftParams, intervals: int | None = None, substeps: int | None = None,
            criterion: bool = False) -> NLPKey:
        m = self.criterion_margin if criterion else 0.0
        return NLPKey(inertia=params.inertia, wheel_inertia=params.wheel_inertia, max_torque=params.max_torque,
                      max_wheel_momentum=params.max_wheel_momentum, intervals=intervals or self.intervals,
                      substeps=substeps or self.substeps, wheel2=self.wheel2, tol=self.tol,
                      max_iter=self.max_iter, max_cpu_time=self.max_cpu_time, print_level=self.print_level,
                      angle_tol=m * math.radians(PAPER_ANGLE_DEG), rate_tol=m * math.radians(PAPER_RATE_DEG_S))


@dataclass(frozen=True)
class Solve:
    """One IPOPT solve: status, iterations, wall time (s) and, on any status, the last iterate.

    ``t`` is the final time (s), ``x`` the (N + 1, 9) node states (SI), ``g`` the (N, 2)
    motor torques (N m), ``substeps`` the RK4 steps per interval used by the NLP.
    """

    status: str
    iterations: int
    wall_time: float
    t: float
    x: FloatArray
    g: FloatArray
    substeps: int
    guess: str

    @property
    def ok(self) -> bool:
        return self.status == SUCCEEDED


@dataclass(frozen=True)
class Maneuver:
    """Minimum-time result toward one rest attitude (index ``rest`` 0/1 of Eq. 13).

    ``solves`` lists every solve in order (guesses, the refinement, the criterion solve);
    ``coarse`` and ``fine`` are the accepted N and 2 N solves to rest (None when not
    converged). ``t_opt`` is the bound (s): the finest converged solve, NaN if none
    converged; ``criterion`` ends inside the paper's criterion set instead of at rest.
    """

    rest: int
    solves: list[Solve] = field(default_factory=list)
    coarse: Solve | None = None
    fine: Solve | None = None
    analytic_t_f: float = math.nan
    criterion: Solve | None = None

    @property
    def t_criterion(self) -> float:
        """Minimum time to the paper's criterion set (s), NaN if that solve did not converge."""
        return self.criterion.t if self.criterion is not None and self.criterion.ok else math.nan

    @property
    def best(self) -> Solve | None:
        return self.fine if self.fine is not None else self.coarse

    @property
    def t_opt(self) -> float:
        b = self.best
        return b.t if b is not None else math.nan


def _scale(x: FloatArray, h_max: float) -> FloatArray:
    s = np.asarray(x, dtype=np.float64).copy()
    s[..., _W] /= W_REF
    s[..., _H] /= h_max
    return s


def _unscale(s: FloatArray, h_max: float) -> FloatArray:
    x = np.asarray(s, dtype=np.float64).copy()
    x[..., _W] *= W_REF
    x[..., _H] *= h_max
    return x


def _check_state(x0: Any, name: str = "x0") -> FloatArray:
    x = np.asarray(x0, dtype=np.float64)
    if x.shape != (STATE_SIZE,) or not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be a finite state row of shape (9,) (q0..q3, w1..w3 rad/s, h1 h2 N m s), "
                         f"got shape {x.shape}")
    if abs(np.linalg.norm(x[_Q]) - 1.0) > 1e-6:
        raise ValueError(f"{name}[_Q] must be a unit quaternion, got norm {np.linalg.norm(x[_Q]):.9g}")
    return x


def _check_quat(q: Any, name: str = "q_target") -> FloatArray:
    v = np.asarray(q, dtype=np.float64)
    if v.shape != (4,) or not np.all(np.isfinite(v)) or abs(np.linalg.norm(v) - 1.0) > 1e-6:
        raise ValueError(f"{name} must be a unit quaternion (4,), scalar first, got {v!r}")
    return v


def analytic_guess(history: dict[str, FloatArray], intervals: int, g_max: float) -> tuple[float, FloatArray,
                                                                                          FloatArray]:
    """(T, node states (N + 1, 9), torques (N, 2)) sampled from a closed-loop history on N equal intervals."""
    t = history["t"]
    t_f = float(t[-1])
    idx = np.rint(np.linspace(0.0, len(t) - 1, intervals + 1)).astype(np.int64)
    x = history["x"][idx]
    g = np.empty((intervals, 2))
    for k in range(intervals):
        g[k] = history["torque"][idx[k]:max(idx[k + 1], idx[k] + 1)].mean(axis=0)
    return t_f, x, np.clip(g, -g_max, g_max)


def _slerp(qa: FloatArray, qb: FloatArray, s: FloatArray) -> FloatArray:
    qb = qb if float(np.dot(qa, qb)) >= 0 else -qb
    omega = math.acos(min(1.0, float(np.dot(qa, qb))))
    if omega < 1e-9:
        return np.repeat(qa[None], len(s), axis=0)
    q = (np.sin((1 - s) * omega)[:, None] * qa + np.sin(s * omega)[:, None] * qb) / math.sin(omega)
    out: FloatArray = q / np.linalg.norm(q, axis=1, keepdims=True)
    return out


def _path_guess(x0: FloatArray, waypoints: list[FloatArray], h_f: FloatArray, intervals: int,
                t_guess: float) -> tuple[float, FloatArray, FloatArray]:
    """Nodes along slerp legs through the waypoints; rates from the quaternion path, wheels linear, no torque."""
    legs = len(waypoints) - 1
    s = np.linspace(0.0, legs, intervals + 1)
    q = np.empty((intervals + 1, 4))
    for leg in range(legs):
        sel = (s >= leg) & (s <= leg + 1)
        q[sel] = _slerp(waypoints[leg], waypoints[leg + 1], s[sel] - leg)
    for k in range(1, intervals + 1):  # keep the sign continuous
        if float(np.dot(q[k], q[k - 1])) < 0:
            q[k] = -q[k]
    dt = t_guess / intervals
    x = np.zeros((intervals + 1, STATE_SIZE))
    x[:, _Q] = q
    dq: FloatArray = np.asarray(np.gradient(q, dt, axis=0))
    # w = 2 vec(q* (x) dq/dt), the rates of the slerped path; zero at its end (rest)
    x[:, _W] = 2 * np.stack([q[:, 0] * dq[:, 1] - q[:, 1] * dq[:, 0] - q[:, 2] * dq[:, 3] + q[:, 3] * dq[:, 2],
                             q[:, 0] * dq[:, 2] - q[:, 2] * dq[:, 0] - q[:, 3] * dq[:, 1] + q[:, 1] * dq[:, 3],
                             q[:, 0] * dq[:, 3] - q[:, 3] * dq[:, 0] - q[:, 1] * dq[:, 2] + q[:, 2] * dq[:, 1]],
                            axis=-1)
    x[-1, _W] = 0.0
    lin = np.linspace(0.0, 1.0, intervals + 1)[:, None]
    x[:, _H] = (1 - lin) * x0[_H] + lin * h_f
    x[0] = x0
    return t_guess, x, np.zeros((intervals, 2))


def bang_bang_time(theta: float, inertia: tuple[float, ...], g_max: float) -> float:
    """Rest-to-rest eigenaxis time 2 sqrt(theta J / g_max) about the largest principal axis, s."""
    return 2.0 * math.sqrt(max(theta, 0.0) * max(inertia) / g_max)


def interpolated_guess(x0: FloatArray, q_f: FloatArray, h_f: FloatArray, intervals: int, inertia: tuple[float, ...],
                       g_max: float) -> tuple[float, FloatArray, FloatArray]:
    """Second guess: slerp q0 -> q_f, rates of that path, wheels linear to h_f, no torque.

    T is twice the eigenaxis bang-bang time (one wheel's authority; the body cannot
    rotate about e3 directly).
    """
    theta = float(quat_error_angle(x0[_Q], q_f))
    return _path_guess(x0, [x0[_Q], q_f], h_f, intervals, 2.0 * bang_bang_time(max(theta, 0.05), inertia, g_max))


def random_guess(rng: np.random.Generator, x0: FloatArray, q_f: FloatArray, h_f: FloatArray, intervals: int,
                 inertia: tuple[float, ...], g_max: float) -> tuple[float, FloatArray, FloatArray]:
    """A multistart guess: slerp through a random waypoint (up to 90 deg off the midpoint), random T.

    The problem has several local minima (different rotation routes); these guesses explore them.
    """
    q_mid = _slerp(x0[_Q], q_f, np.array([0.5]))[0]
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = rng.uniform(0.0, math.pi / 2)
    dq = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])
    w0, w1, w2, w3 = q_mid
    b0, b1, b2, b3 = dq
    q_way = np.array([w0 * b0 - w1 * b1 - w2 * b2 - w3 * b3, w0 * b1 + w1 * b0 + w2 * b3 - w3 * b2,
                      w0 * b2 - w1 * b3 + w2 * b0 + w3 * b1, w0 * b3 + w1 * b2 - w2 * b1 + w3 * b0])
    theta = float(quat_error_angle(x0[_Q], q_f))
    t_guess = rng.uniform(1.0, 3.0) * bang_bang_time(max(theta, 0.05), inertia, g_max)
    return _path_guess(x0, [x0[_Q], q_way, q_f], h_f, intervals, t_guess)


def _solve(x0: FloatArray, q_f: FloatArray, params: SpacecraftParams, options: OptimalOptions, key: NLPKey,
           guess: tuple[float, FloatArray, FloatArray], name: str) -> Solve:
    solver, bounds = build_nlp(key)
    t_g, x_g, g_g = guess
    h_max = params.max_wheel_momentum
    z0 = np.concatenate([[t_g / T_REF], _scale(x_g, h_max).reshape(-1), (g_g / params.max_torque).reshape(-1)])
    z0 = np.clip(z0, bounds["lbx"], bounds["ubx"])
    p = np.concatenate([_scale(x0, h_max), q_f])
    start = time.perf_counter()
    sol = solver(x0=z0, p=p, **bounds)
    wall = time.perf_counter() - start
    stats = solver.stats()
    z = np.asarray(sol["x"]).reshape(-1)
    n = key.intervals
    x = _unscale(z[1:1 + STATE_SIZE * (n + 1)].reshape(n + 1, STATE_SIZE), h_max)
    # IPOPT may pass a bound by its bound_relax_factor (1e-8); the env would clip it anyway
    g = np.clip(z[1 + STATE_SIZE * (n + 1):].reshape(n, 2), -1.0, 1.0) * params.max_torque
    return Solve(status=str(stats["return_status"]), iterations=int(stats["iter_count"]), wall_time=wall,
                 t=float(z[0] * T_REF), x=x, g=g, substeps=key.substeps, guess=name)


def _refined_guess(s: Solve, params: SpacecraftParams) -> tuple[float, FloatArray, FloatArray]:
    """The N solution on 2 N intervals: each control held over two halves, midpoints by replay."""
    n = len(s.g)
    x = np.empty((2 * n + 1, STATE_SIZE))
    x[0::2] = s.x
    dt = s.t / n
    for k in range(n):
        x[2 * k + 1] = propagate(s.x[k][None], s.g[k][None], params.as_row(), dt / 2,
                                 integration_step=dt / s.substeps)[0][0]
    return s.t, x, np.repeat(s.g, 2, axis=0)


def solve_to_attitude(x0: Any, q_target: Any, params: SpacecraftParams | None = None,
                      options: OptimalOptions | None = None, *,
                      guesses: list[tuple[str, tuple[float, FloatArray, FloatArray]]] | None = None) -> Maneuver:
    """Minimum time from ``x0`` to rest at ``q_target`` (either sign); every solve is recorded.

    ``guesses`` are tried in order, (name, (T s, nodes (N + 1, 9), torques (N, 2)));
    by default the interpolated guess. The state must be able to rest at ``q_target``
    (H in the wheel plane there), otherwise IPOPT reports infeasibility.
    """
    params = params or SpacecraftParams()
    options = options or OptimalOptions()
    x0 = _check_state(x0)
    q_f = _check_quat(q_target)
    if guesses is None:
        h_n = total_momentum_inertial(x0, params.as_row())
        from ssap_env.attitude import dcm_from_quat
        h_f = (dcm_from_quat(q_f).T @ h_n)[0:2]
        guesses = [("interpolated", interpolated_guess(x0, q_f, h_f, options.intervals, params.inertia,
                                                       params.max_torque))]
    man = Maneuver(rest=-1)
    key = options.key(params)
    for name, guess in guesses:
        s = _solve(x0, q_f, params, options, key, guess, name)
        man.solves.append(s)
        if s.ok and (man.coarse is None or s.t < man.coarse.t):
            man = replace(man, coarse=s)
    if options.refine and man.coarse is not None:
        sub = options.substeps // 2 if options.substeps % 2 == 0 else options.substeps
        fine_key = options.key(params, intervals=2 * options.intervals, substeps=sub)
        s = _solve(x0, q_f, params, options, fine_key, _refined_guess(man.coarse, params), "refined")
        man.solves.append(s)
        if s.ok:
            man = replace(man, fine=s)
    best = man.best
    if options.criterion and best is not None:
        key_c = options.key(params, intervals=len(best.g), substeps=best.substeps, criterion=True)
        s = _solve(x0, q_f, params, options, key_c, (best.t, best.x, best.g), "criterion")
        man.solves.append(s)
        man = replace(man, criterion=s)
    return man


def _geometry(x0: FloatArray, target: Any, sigma_b: Any, params: SpacecraftParams) -> Geometry:
    h_n = total_momentum_inertial(x0, params.as_row())
    return rest_attitudes(sigma_b, h_n, np.asarray(target, dtype=np.float64))


def solve_min_time(x0: Any, target: Any, sigma_b: Any, params: SpacecraftParams | None = None,
                   options: OptimalOptions | None = None, *, rests: tuple[int, ...] = (0, 1),
                   analytic_t_max: float = 1500.0, seed: int = 0) -> list[Maneuver]:
    """Minimum-time maneuvers from ``x0`` to rest pointing ``sigma_b`` (body) at ``target`` (inertial).

    One :class:`Maneuver` per requested rest attitude of Eq. 13, each warm started from
    the analytic law flown to that rest attitude (its t_f is recorded as
    ``analytic_t_f``), then the interpolated guess and ``options.multistart`` random ones
    (generator seeded by ``seed``).
    """
    params = params or SpacecraftParams()
    options = options or OptimalOptions()
    x0 = _check_state(x0)
    geo = _geometry(x0, target, sigma_b, params)
    rng = np.random.default_rng(seed)
    out = []
    for k in rests:
        if k not in (0, 1):
            raise ValueError(f"rests must contain 0 and/or 1 (the two Eq. 13 solutions), got {rests!r}")
        ctrl = ControllerParams(target_solution="first" if k == 0 else "second")
        r = run_states(x0[None], params, geo, ctrl, t_max=analytic_t_max)
        t_f = float(r.t_f[0])
        guesses: list[tuple[str, tuple[float, FloatArray, FloatArray]]] = []
        if math.isfinite(t_f):
            hist = simulate_history(x0, params.as_row(), geo.c_in[0], geo.euler[0, k, [0, 2]], ctrl, duration=t_f)
            guesses.append(("analytic", analytic_guess(hist, options.intervals, params.max_torque)))
        q_f, h_f = geo.quat[0, k], geo.wheel_momentum[0, k]
        guesses.append(("interpolated", interpolated_guess(x0, q_f, h_f, options.intervals, params.inertia,
                                                           params.max_torque)))
        for j in range(options.multistart):
            guesses.append((f"random{j}", random_guess(rng, x0, q_f, h_f, options.intervals, params.inertia,
                                                       params.max_torque)))
        man = solve_to_attitude(x0, geo.quat[0, k], params, options, guesses=guesses)
        out.append(replace(man, rest=k, analytic_t_f=t_f))
    return out


def replay(x0: Any, solve: Solve, params: SpacecraftParams | None = None, *,
           integration_step: float | None = None) -> FloatArray:
    """Fly the solve's torques in the env's physics; node states (N + 1, 9).

    Default RK4 step: the NLP's (T / (N substeps)); pass ``integration_step`` to replay
    finer (e.g. the env's 0.05 s).
    """
    params = params or SpacecraftParams()
    row = params.as_row()
    n = len(solve.g)
    dt = solve.t / n
    h = dt / solve.substeps if integration_step is None else integration_step
    x = np.empty((n + 1, STATE_SIZE))
    x[0] = _check_state(x0)
    for k in range(n):
        x[k + 1] = propagate(x[k][None], solve.g[k][None], row, dt, mode="torque", integration_step=h)[0][0]
    return x


def criterion_errors(x: Any, q_rest: Any) -> tuple[float, float]:
    """(attitude error to q_rest in deg, |w| in deg/s) of a state row: the paper's criterion quantities."""
    x = np.asarray(x, dtype=np.float64)
    return (math.degrees(float(quat_error_angle(x[_Q], np.asarray(q_rest)))),
            math.degrees(float(np.linalg.norm(x[_W]))))


def close_with_lqr(x: Any, target: Any, sigma_b: Any, params: SpacecraftParams | None = None, *,
                   control_period: float = 0.1, t_max: float = 120.0) -> tuple[float, FloatArray, bool]:
    """Fly the env's LQR (torque mode) from state ``x`` until the paper's criterion; (time s, state, success).

    Returns time 0 when ``x`` already meets the criterion. The LQR aims at the first
    Eq. 13 rest attitude (``baselines.policies.lqr.LQRPolicy``); the env's criterion is the nearer one.
    """
    import gymnasium as gym

    import ssap_env  # noqa: F401  (registers the env ids)
    from baselines.policies.lqr import LQRPolicy

    params = params or SpacecraftParams()
    x = _check_state(x, "x")
    env = gym.make("UnderactuatedPointing-v0", action_mode="torque", control_period=control_period,
                   params=params, sensor_axis=list(np.asarray(sigma_b, dtype=np.float64)),
                   max_episode_steps=int(math.ceil(t_max / control_period)))
    obs, info = env.reset(options={"attitude": x[_Q], "rates": x[_W], "wheel_momentum": x[_H],
                                   "target": np.asarray(target, dtype=np.float64)})
    if info["attitude_error_deg"] < PAPER_ANGLE_DEG and np.degrees(np.linalg.norm(x[_W])) < PAPER_RATE_DEG_S:
        return 0.0, x, True
    policy = LQRPolicy(env)
    t = 0.0
    while True:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        t = float(info["time"])
        if terminated or truncated:
            break
    state = np.concatenate([info["attitude"], info["rates"], info["wheel_momentum"]])
    env.close()
    return t, state, bool(info["is_success"])
