"""One compiled env transition for a batch: act, integrate, observe, reward.

Shared by :class:`~ssap_env.env.UnderactuatedPointingEnv` (a batch of one) and
:class:`~ssap_env.vector_env.UnderactuatedPointingVectorEnv`. Per-episode constants
(target frame, rest attitudes, sensor axis, observation scales) live in a *task row*
built by :func:`task_rows`; the physics is :mod:`ssap_env.dynamics` (its blocked SIMD
integrator); every row layout is :mod:`ssap_env.layout`.

A step takes a block of :data:`~ssap_env.dynamics.BLOCK` envs at a time: the actions are
clipped and scaled into the block buffer, the block is integrated (SIMD across envs),
and then each env's observation and reward terms are written by :func:`_evaluate`
(scalar: it takes three atan2, which do not vectorize).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.attitude import dcm_entries, dcm_product_entries, error_angle, rotation_vector
from ssap_env.dynamics import (
    B_ACC,
    B_U,
    BLOCK,
    BUFFER_SIZE,
    INCREMENT,
    MOMENTUM,
    N_ACC,
    ROW0,
    TORQUE,
    body_momentum,
    gather_block,
    increment_command,
    integrate_block,
    scatter_state,
)
from ssap_env.jit import kernel
from ssap_env.layout import (
    K_CIN,
    K_JSHOWN,
    K_POBS,
    K_REST,
    K_SIGMA,
    K_TAU,
    K_WSCALE,
    N_REWARD_CONFIG,
    O_ATT,
    O_CIB,
    O_EVEC,
    O_H,
    O_HDIR,
    O_HOFF,
    O_J,
    O_POINT,
    O_SIGMA,
    O_TAU,
    O_W,
    O_WFINE,
    OBS,
    OBS_HIGH,
    OBS_LOW,
    OBS_SIZE,
    OBSERVATION_CODES,
    OBSERVATIONS,
    P_GMAX,
    P_HMAX,
    P_TAUH,
    PRECISION_ANGLE_FLOOR,
    PRECISION_MOMENTUM_FLOOR,
    PRECISION_RATE_FLOOR,
    RW_ANGLE,
    RW_ATT,
    RW_BONUS,
    RW_DT,
    RW_EFFORT,
    RW_RATE,
    RW_RATE_TOL,
    RW_SHAPE,
    RW_SHAPE_GAMMA,
    RW_TIME,
    T_ATT,
    T_EFF1,
    T_EFF2,
    T_EFFSQ,
    T_HSAT,
    T_POINT,
    T_R_ATT,
    T_R_EFFORT,
    T_R_RATE,
    T_R_SHAPE,
    T_R_SUCCESS,
    T_R_TIME,
    T_RATE,
    T_REWARD,
    T_SUCCESS,
    T_TSAT,
    TASK,
    TASK_SIZE,
    TERM_NAMES,
    TERM_SIZE,
    TERMS,
    X_H,
    X_Q,
    X_W,
)

__all__ = ["OBS_SIZE", "OBS_LOW", "OBS_HIGH", "TASK_SIZE", "TERM_SIZE", "TERM_NAMES", "N_REWARD_CONFIG",
           "observe", "observe_kernel", "step_kernel", "observation_code", "observation_entries", "kernel_variant",
           "potentials", "variant_rows", "check_step", "UNKNOWN_MODE",
           "task_rows", "OBS", "TERMS", "TASK"]

FloatArray = NDArray[np.float64]
#: observations are float32 (the Gymnasium space's dtype); everything else is float64
ObsArray = NDArray[np.float32]
N_PARAM_OBS = TASK.field("param_obs").size


@kernel(inline=True)
def _nearer_rest(task: FloatArray, q0: float, q1: float, q2: float, q3: float) -> tuple[float, int]:
    """(Delta-theta, index) of the nearer of the task's two rest attitudes to attitude q."""
    best = math.pi
    nearer = 0
    for k in range(2):
        o = K_REST + 4 * k
        e = error_angle(task[o], task[o + 1], task[o + 2], task[o + 3], q0, q1, q2, q3)
        if e < best:
            best, nearer = e, k
    return best, nearer


@kernel(inline=True)
def _potential(best: float, rate: float, success: float, rw: FloatArray) -> float:
    """Shaping potential Phi = -ln(1 + Delta-theta / tol) - ln(1 + |w| / tol_rate); 0 once the criterion holds.

    Logarithmic, so each factor of ten closer to the target is worth the same: 10 deg to
    1 deg as much as 1 deg to 0.1 deg, where v0's linear terms give almost nothing.
    """
    if success > 0.0:
        return 0.0
    return -(math.log1p(best / rw[RW_ANGLE]) + math.log1p(rate / rw[RW_RATE_TOL]))


@kernel(inline=True)
def _state_potential(x: FloatArray, task: FloatArray, rw: FloatArray) -> float:
    """:func:`_potential` of a state row (the shaping term's Phi(s) before a step)."""
    best, _ = _nearer_rest(task, x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3])
    rate = math.sqrt(x[X_W] * x[X_W] + x[X_W + 1] * x[X_W + 1] + x[X_W + 2] * x[X_W + 2])
    success = 1.0 if (best < rw[RW_ANGLE] and rate < rw[RW_RATE_TOL]) else 0.0
    return _potential(best, rate, success, rw)


@kernel(inline=True)
def _symlog(v: float, floor: float, inv_span: float) -> float:
    """sign(v) min(1, ln(1 + |v| / floor) inv_span) (:data:`ssap_env.layout.OBS_PRECISION`)."""
    m = min(1.0, math.log1p(abs(v) / floor) * inv_span)
    return m if v >= 0.0 else -m


# Not inlined: only the precision observation calls it, and inlining it into _evaluate slowed v0's step by ~65 ns
# per env (LLVM optimizes the hot path worse with the large never-taken branch in it).
@kernel
def _precision_entries(x: FloatArray, p: FloatArray, task: FloatArray, obs: ObsArray) -> None:
    """The fine-scale entries of the precision observation (:data:`ssap_env.layout.OBS_PRECISION`).

    Written by the batch drivers after :func:`_evaluate`, in a pass of their own, only for a
    precision observation: a branch for them inside ``_evaluate`` slowed v0's step by ~65 ns per env.
    """
    _, nearer = _nearer_rest(task, x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3])
    o = K_REST + 4 * nearer
    e1, e2, e3, p0, p1, p2, p3 = rotation_vector(x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3],
                                                  task[o], task[o + 1], task[o + 2], task[o + 3])
    span = 1.0 / math.log1p(math.pi / PRECISION_ANGLE_FLOOR)
    obs[O_EVEC] = _symlog(e1, PRECISION_ANGLE_FLOOR, span)
    obs[O_EVEC + 1] = _symlog(e2, PRECISION_ANGLE_FLOOR, span)
    obs[O_EVEC + 2] = _symlog(e3, PRECISION_ANGLE_FLOOR, span)
    span = 1.0 / math.log1p(task[K_WSCALE] / PRECISION_RATE_FLOOR)
    w1, w2, w3 = x[X_W], x[X_W + 1], x[X_W + 2]
    obs[O_WFINE] = _symlog(w1, PRECISION_RATE_FLOOR, span)
    obs[O_WFINE + 1] = _symlog(w2, PRECISION_RATE_FLOOR, span)
    obs[O_WFINE + 2] = _symlog(w3, PRECISION_RATE_FLOOR, span)
    # at rest in attitude r = q (x) p all of H_B sits in the wheels: h_rest = first two entries of C(p)^T H_B
    h1, h2 = x[X_H], x[X_H + 1]
    # with the inertia the observation shows (a flight computer told the nominal J computes H with it)
    hb1, hb2, hb3 = body_momentum(w1, w2, w3, h1, h2, task[K_JSHOWN], task[K_JSHOWN + 1], task[K_JSHOWN + 2])
    c00, c01, _, c10, c11, _, c20, c21, _ = dcm_entries(p0, p1, p2, p3)
    span = 1.0 / math.log1p(2.2 * p[P_HMAX] / PRECISION_MOMENTUM_FLOOR)
    obs[O_HOFF] = _symlog(h1 - (c00 * hb1 + c10 * hb2 + c20 * hb3), PRECISION_MOMENTUM_FLOOR, span)
    obs[O_HOFF + 1] = _symlog(h2 - (c01 * hb1 + c11 * hb2 + c21 * hb3), PRECISION_MOMENTUM_FLOOR, span)


@kernel(inline=True)
def _evaluate(x: FloatArray, p: FloatArray, task: FloatArray, rw: FloatArray, e1: float, e2: float, esq: float,
              tsat: float, hsat: float, obs: ObsArray, terms: FloatArray, a_sq: float) -> None:
    """Write the observation and reward terms of one state row (the step's accumulators given).

    The shaping term (:func:`_add_shaping`) and the precision entries (:func:`_precision_entries`)
    are passes of their own. Allocation-free: this runs once per env step on the hot path.
    """
    q0, q1, q2, q3 = x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3]
    c_ib = dcm_product_entries(task, K_CIN, q0, q1, q2, q3)  # C_IB = C_IN C_NB
    ta, tb, tc = task[K_TAU], task[K_TAU + 1], task[K_TAU + 2]
    s0, s1, s2 = task[K_SIGMA], task[K_SIGMA + 1], task[K_SIGMA + 2]
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    for r in range(3):
        b0, b1, b2 = c_ib[3 * r], c_ib[3 * r + 1], c_ib[3 * r + 2]
        obs[O_CIB + 3 * r] = b0
        obs[O_CIB + 3 * r + 1] = b1
        obs[O_CIB + 3 * r + 2] = b2
        # tau_B = C_IB^T tau_I
        tr = ta if r == 0 else (tb if r == 1 else tc)
        t0 += b0 * tr
        t1 += b1 * tr
        t2 += b2 * tr
        if r == 2:  # direction of H in body components = row 3 of C_IB
            obs[O_HDIR] = b0
            obs[O_HDIR + 1] = b1
            obs[O_HDIR + 2] = b2
    wsc = task[K_WSCALE]
    obs[O_W] = x[X_W] / wsc
    obs[O_W + 1] = x[X_W + 1] / wsc
    obs[O_W + 2] = x[X_W + 2] / wsc
    obs[O_H] = x[X_H] / p[P_HMAX]
    obs[O_H + 1] = x[X_H + 1] / p[P_HMAX]
    obs[O_SIGMA] = s0
    obs[O_SIGMA + 1] = s1
    obs[O_SIGMA + 2] = s2
    obs[O_TAU] = t0
    obs[O_TAU + 1] = t1
    obs[O_TAU + 2] = t2
    c0 = s1 * t2 - s2 * t1
    c1 = s2 * t0 - s0 * t2
    c2 = s0 * t1 - s1 * t0
    pointing = math.atan2(math.sqrt(c0 * c0 + c1 * c1 + c2 * c2), s0 * t0 + s1 * t1 + s2 * t2)
    best = math.pi
    for k in range(2):
        o = K_REST + 4 * k
        best = min(best, error_angle(task[o], task[o + 1], task[o + 2], task[o + 3], q0, q1, q2, q3))
    obs[O_ATT] = best / math.pi
    obs[O_POINT] = pointing / math.pi
    for j in range(N_PARAM_OBS):
        obs[O_J + j] = task[K_POBS + j]

    rate = math.sqrt(x[X_W] * x[X_W] + x[X_W + 1] * x[X_W + 1] + x[X_W + 2] * x[X_W + 2])
    success = 1.0 if (best < rw[RW_ANGLE] and rate < rw[RW_RATE_TOL]) else 0.0
    dt = rw[RW_DT]
    r_att = -rw[RW_ATT] * best / math.pi * dt
    r_rate = -rw[RW_RATE] * rate * dt
    r_eff = -rw[RW_EFFORT] * 0.5 * a_sq * dt
    r_suc = rw[RW_BONUS] * success
    r_time = -rw[RW_TIME] * dt
    terms[T_REWARD] = r_att + r_rate + r_eff + r_suc + r_time
    terms[T_R_ATT] = r_att
    terms[T_R_RATE] = r_rate
    terms[T_R_EFFORT] = r_eff
    terms[T_R_SUCCESS] = r_suc
    terms[T_ATT] = best
    terms[T_POINT] = pointing
    terms[T_RATE] = rate
    terms[T_SUCCESS] = success
    terms[T_TSAT] = tsat
    terms[T_HSAT] = hsat
    terms[T_EFF1] = e1
    terms[T_EFF2] = e2
    terms[T_EFFSQ] = esq
    terms[T_R_TIME] = r_time
    terms[T_R_SHAPE] = 0.0


@kernel(inline=True)
def _add_shaping(terms: FloatArray, rw: FloatArray, phi_before: float) -> None:
    """Add the shaping term w (gamma Phi(s') - Phi(s)) to a row of terms written by :func:`_evaluate`.

    A pass of its own, only when the shaping weight is not 0: v0's step never sees it.
    """
    r_shape = rw[RW_SHAPE] * (rw[RW_SHAPE_GAMMA] * _potential(terms[T_ATT], terms[T_RATE], terms[T_SUCCESS], rw)
                              - phi_before)
    terms[T_REWARD] += r_shape
    terms[T_R_SHAPE] = r_shape


_PRECISION = OBSERVATION_CODES["precision"]


@kernel(inline=True)
def observation_entries(code: int, x: FloatArray, p: FloatArray, task: FloatArray, obs: ObsArray) -> None:
    """The entries of observation ``code`` beyond the standard ones (:data:`ssap_env.layout.OBSERVATION_CODES`),
    written after :func:`_evaluate`: one branch per observation layout that has them."""
    if code == _PRECISION:
        _precision_entries(x, p, task, obs)


def _make_observe(code: int) -> Any:
    @kernel
    def observe(x: FloatArray, p: FloatArray, task: FloatArray, rw: FloatArray, obs: ObsArray,
                terms: FloatArray) -> None:
        for i in range(x.shape[0]):
            _evaluate(x[i], p[i], task[i], rw, 0.0, 0.0, 0.0, 0.0, 0.0, obs[i], terms[i], 0.0)
            if code != 0:
                observation_entries(code, x[i], p[i], task[i], obs[i])
            for name in (T_REWARD, T_R_ATT, T_R_RATE, T_R_EFFORT, T_R_SUCCESS, T_R_TIME, T_R_SHAPE):
                terms[i, name] = 0.0

    return observe


def observation_code(observation: str) -> int:
    """The kernels' code of an observation layout by name; raises naming the allowed ones."""
    if observation not in OBSERVATIONS:
        raise ValueError(f"observation must be one of {sorted(OBSERVATIONS)}, got {observation!r}")
    return OBSERVATION_CODES[observation]


@functools.cache
def observe_kernel(observation: str) -> Any:
    """``observe(x, p, task, rw, obs, terms)``: observation and terms of a batch without moving it.

    Used at reset (reward 0; serial: cheap). One compiled kernel per observation
    (:data:`ssap_env.layout.OBSERVATIONS`), built on first use, so that a standard env
    never compiles the precision entries (see :func:`step_kernel`).
    """
    return _make_observe(observation_code(observation))


def observe(x: FloatArray, p: FloatArray, task: FloatArray, rw: FloatArray, obs: ObsArray, terms: FloatArray,
            observation: str = "standard") -> None:
    """:func:`observe_kernel` of ``observation``, called once (tools and tests; the envs keep the kernel)."""
    observe_kernel(observation)(x, p, task, rw, obs, terms)


@kernel
def step_blocks(b_lo: int, b_hi: int, x: FloatArray, actions: FloatArray, mode: int, p: FloatArray,
                 task: FloatArray, rw: FloatArray, n_sub: int, obs: ObsArray, terms: FloatArray,
                 clipped: FloatArray) -> None:
    """Blocks ``b_lo`` to ``b_hi`` of a batch step: the standard observation and the terms without shaping.

    The shaping term and the precision entries are passes of their own (:func:`variant_rows`), in the
    kernels of the variants that have them: v0's kernels never compile them."""
    buf = np.empty(BUFFER_SIZE)
    n = x.shape[0]
    dt = rw[RW_DT] / n_sub
    held = TORQUE if mode == TORQUE else MOMENTUM  # an increment action is integrated as a momentum command
    for b in range(b_lo, b_hi):
        lo = b * BLOCK
        count = min(BLOCK, n - lo)
        gather_block(buf, lo, count, x, p)
        for lane in range(count):
            i = lo + lane
            a1 = min(1.0, max(-1.0, actions[i, 0]))
            a2 = min(1.0, max(-1.0, actions[i, 1]))
            clipped[i] = 1.0 if (a1 != actions[i, 0] or a2 != actions[i, 1]) else 0.0
            # an explicit dispatch: a mode added to MODES must be handled here too
            if mode == TORQUE:
                buf[B_U * BLOCK + lane] = a1 * p[i, P_GMAX]
                buf[(B_U + 1) * BLOCK + lane] = a2 * p[i, P_GMAX]
            elif mode == MOMENTUM:
                buf[B_U * BLOCK + lane] = a1 * p[i, P_HMAX]
                buf[(B_U + 1) * BLOCK + lane] = a2 * p[i, P_HMAX]
            elif mode == INCREMENT:
                buf[B_U * BLOCK + lane] = increment_command(x[i, X_H], a1, p[i, P_GMAX], p[i, P_HMAX], p[i, P_TAUH],
                                                            rw[RW_DT])
                buf[(B_U + 1) * BLOCK + lane] = increment_command(x[i, X_H + 1], a2, p[i, P_GMAX], p[i, P_HMAX],
                                                                  p[i, P_TAUH], rw[RW_DT])
        integrate_block(buf, held, n_sub, dt, count)
        scatter_state(buf, lo, count, x)
        for lane in range(count):
            i = lo + lane
            a1 = min(1.0, max(-1.0, actions[i, 0]))
            a2 = min(1.0, max(-1.0, actions[i, 1]))
            _evaluate(x[i], p[i], task[i], rw, buf[B_ACC * BLOCK + lane], buf[(B_ACC + 1) * BLOCK + lane],
                      buf[(B_ACC + 2) * BLOCK + lane], buf[(B_ACC + 3) * BLOCK + lane],
                      buf[(B_ACC + 4) * BLOCK + lane], obs[i], terms[i], a1 * a1 + a2 * a2)


@kernel
def potentials(lo: int, hi: int, x: FloatArray, task: FloatArray, rw: FloatArray) -> FloatArray:
    """Shaping potential Phi of state rows ``lo`` to ``hi`` (before their step)."""
    phi = np.empty(hi - lo)
    for i in range(lo, hi):
        phi[i - lo] = _state_potential(x[i], task[i], rw)
    return phi


@kernel
def variant_rows(lo: int, hi: int, x: FloatArray, p: FloatArray, task: FloatArray, rw: FloatArray, obs: ObsArray,
                 terms: FloatArray, shaping: bool, phi: FloatArray, code: int) -> None:
    """After the step of rows ``lo`` to ``hi``: the shaping term (Phi before the step in ``phi``) and the
    entries of observation ``code`` beyond the standard ones, each where the variant has it."""
    for i in range(lo, hi):
        if shaping:
            _add_shaping(terms[i], rw, phi[i - lo])
        if code != 0:
            observation_entries(code, x[i], p[i], task[i], obs[i])


@kernel
def _first_nonfinite(actions: FloatArray) -> int:
    for i in range(actions.shape[0]):
        if not (math.isfinite(actions[i, 0]) and math.isfinite(actions[i, 1])):
            return i
    return -1


#: what the step kernels return for an action-mode code they do not know (nothing is changed then)
UNKNOWN_MODE = -2


@kernel(inline=True)
def check_step(actions: FloatArray, mode: int) -> int:
    """What a step kernel returns before touching anything: ``UNKNOWN_MODE``, the first row
    whose action is not finite, or -1 when the step can go ahead."""
    if mode != TORQUE and mode != MOMENTUM and mode != INCREMENT:
        return UNKNOWN_MODE
    return _first_nonfinite(actions)


def _make_step(code: int, shaping: bool) -> Any:
    @kernel
    def step(x: FloatArray, actions: FloatArray, mode: int, p: FloatArray, task: FloatArray, rw: FloatArray,
             n_sub: int, obs: ObsArray, terms: FloatArray, clipped: FloatArray) -> int:
        bad = check_step(actions, mode)
        if bad != -1:
            return bad
        n = x.shape[0]
        # the observation code and shaping are constants of this kernel: numba drops the branches, and the code
        # they call, from the kernels of the variants without them. ROW0: see ssap_env.dynamics.
        phi = potentials(ROW0, n, x, task, rw) if shaping else np.empty(0)
        step_blocks(ROW0, (n + BLOCK - 1) // BLOCK, x, actions, mode, p, task, rw, n_sub, obs, terms, clipped)
        if shaping or code != 0:
            variant_rows(ROW0, n, x, p, task, rw, obs, terms, shaping, phi, code)
        return -1

    return step


def kernel_variant(observation: str, shaping_weight: float) -> tuple[str, bool]:
    """The arguments of :func:`step_kernel` for an env's ``observation`` and ``shaping_weight`` keywords."""
    observation_code(observation)
    return observation, shaping_weight != 0.0


@functools.cache
def step_kernel(observation: str = "standard", shaping: bool = False) -> Any:
    """``step(x, actions, mode, p, task, rw, n_sub, obs, terms, clipped) -> int`` of one variant (serial).

    Applies normalized actions in [-1, 1]^2 for one control period, in place, and returns
    the index of the first row whose action is not finite (nothing is changed then),
    ``UNKNOWN_MODE`` for a mode code not in ``MODES``, or -1. Actions outside [-1, 1] are
    clipped and flagged in ``clipped``. Mode ``MODES["torque"]`` scales actions by g_max
    (motor torque), ``MODES["momentum"]`` by h_max (commanded wheel momentum),
    ``MODES["increment"]`` adds a^3 g_max (2 tau_h + dt) to each wheel's momentum
    (:func:`ssap_env.dynamics.increment_command`) for the momentum command. The period is
    ``rw[RW_DT]``, in ``n_sub`` RK4 steps. ``shaping``: the reward config's shaping weight
    is not 0. A compiled function called directly: the single env's step pays no Python
    wrapper.

    One kernel per variant (observation, shaping), built on first use with both as
    constants: numba compiles only the code that variant runs (v0's kernel has neither
    the precision entries nor the shaping term), and caches it per machine.
    """
    return _make_step(observation_code(observation), bool(shaping))


def task_rows(geo_c_in: FloatArray, geo_quat: FloatArray, sigma_b: FloatArray, alpha: FloatArray,
              param_obs: FloatArray, w_scale: FloatArray, shown_inertia: FloatArray) -> FloatArray:
    """Pack per-episode constants (batched) into task rows (:data:`ssap_env.layout.TASK`)."""
    n = geo_c_in.shape[0]
    task = np.empty((n, TASK_SIZE))
    task[:, TASK["c_in"]] = geo_c_in.reshape(n, 9)
    task[:, TASK["rest_attitudes"]] = geo_quat.reshape(n, 8)
    task[:, TASK["sensor_axis"]] = sigma_b
    tau = TASK["target"]
    task[:, tau.start] = np.cos(alpha)
    task[:, tau.start + 1] = 0.0
    task[:, tau.start + 2] = np.sin(alpha)
    task[:, TASK["param_obs"]] = param_obs
    task[:, K_WSCALE] = w_scale
    task[:, TASK["shown_inertia"]] = shown_inertia
    return task


assert N_ACC == 5 and OBS_SIZE == OBS.size


@kernel
def evaluate_rows(x: FloatArray, p: FloatArray, task: FloatArray, rw: FloatArray, acc: FloatArray,
                  a_sq: FloatArray, obs: ObsArray, terms: FloatArray, phi_before: FloatArray, code: int) -> None:
    """:func:`_evaluate` for a batch with the step's accumulators ``acc`` (N, N_ACC) given (the realistic path).

    The realistic path calls it twice: with the true state for the terms, and with the
    measured state for the observation. ``phi_before``: :func:`state_potentials` of the
    true states before the step; ``code``: the observation's (:func:`observation_code`).
    """
    for i in range(x.shape[0]):
        _evaluate(x[i], p[i], task[i], rw, acc[i, 0], acc[i, 1], acc[i, 2], acc[i, 3], acc[i, 4], obs[i], terms[i],
                  a_sq[i])
        if rw[RW_SHAPE] != 0.0:
            _add_shaping(terms[i], rw, phi_before[i])
        if code != 0:
            observation_entries(code, x[i], p[i], task[i], obs[i])


@kernel
def state_potentials(x: FloatArray, task: FloatArray, rw: FloatArray) -> FloatArray:
    """Shaping potential Phi of each state row (0 where the shaping weight is 0)."""
    out = np.zeros(x.shape[0])
    if rw[RW_SHAPE] != 0.0:
        for i in range(x.shape[0]):
            out[i] = _state_potential(x[i], task[i], rw)
    return out


@kernel
def increment_commands(x: FloatArray, actions: FloatArray, p: FloatArray, period: float) -> FloatArray:
    """Momentum commands (N, 2), N m s, of clipped ``"increment"`` actions at states ``x`` (the realistic path)."""
    u = np.empty((x.shape[0], 2))
    for i in range(x.shape[0]):
        for k in range(2):
            u[i, k] = increment_command(x[i, X_H + k], actions[i, k], p[i, P_GMAX], p[i, P_HMAX], p[i, P_TAUH],
                                        period)
    return u


__all__ += ["evaluate_rows", "state_potentials", "increment_commands"]
