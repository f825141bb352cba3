"""The minimum-time NLP (CasADi + IPOPT): direct multiple shooting with the env's RK4.

Decision variables (all scaled to order one): the final time T = T_REF tau, the
states at the N + 1 grid nodes (quaternion as is, rates / w_ref, wheel momenta / h_max)
and N piecewise-constant motor torques u = g / g_max in [-1, 1] (or u2 = 0 with only
wheel 1). Each interval of length T / N is integrated by ``substeps`` RK4 steps of the
exact coupled equations of :mod:`ssap_env.dynamics` (quaternion renormalized after
every step, as the env does), so the env replays the controls with
``propagate(..., duration=T / N, integration_step=T / (N substeps))`` on the same
arithmetic.

Terminal conditions: the vector part of q_f^* (x) q_N is zero (either quaternion sign)
and w1 = w2 = 0. That is five conditions for the five degrees of freedom left by the
four invariants (|q| = 1, H_N constant): at the rest attitude, H_N fixed forces
w3 = (C_BN H_N)_3 / J3 = 0 and h = h_f, so imposing them as well would make the
constraint Jacobian rank-deficient and IPOPT fail (LICQ). With ``angle_tol > 0`` the
end only has to lie within the paper's criterion set instead (eigenaxis angle and |w|
bounded: two inequalities): the time an ideal policy needs to *meet the criterion*,
which is what the env's t_f measures.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ssap_env.layout import STATE

_Q, _W, _H = STATE["attitude"], STATE["rates"], STATE["wheel_momentum"]  # slices of a state row

__all__ = ["NLPKey", "build_nlp", "W_REF", "T_REF", "STATE_SIZE"]

FloatArray = NDArray[np.float64]
STATE_SIZE = 9
#: rate scale of the decision variables, rad/s (about 1 deg/s: the optimal maneuvers' order)
W_REF = 0.02
#: time scale of the decision variable tau = T / T_REF, s
T_REF = 100.0


@dataclass(frozen=True)
class NLPKey:
    """Everything that fixes the NLP's structure and constants (hashable: solvers are cached by it)."""

    inertia: tuple[float, float, float]
    wheel_inertia: float
    max_torque: float
    max_wheel_momentum: float
    intervals: int
    substeps: int
    wheel2: bool
    tol: float
    max_iter: int
    max_cpu_time: float
    print_level: int
    #: > 0: end anywhere within this eigenaxis angle (rad) and rate (rad/s) of rest instead of exactly at rest
    angle_tol: float = 0.0
    rate_tol: float = 0.0


def _derivative(x: Any, g: Any, key: NLPKey) -> Any:
    """dx/dt of the coupled equations (ssap_env.dynamics module docstring), SI state."""
    j1, j2, j3 = key.inertia
    jw = key.wheel_inertia
    q0, q1, q2, q3 = x[0], x[1], x[2], x[3]
    w1, w2, w3 = x[4], x[5], x[6]
    hb1, hb2, hb3 = j1 * w1 + x[7], j2 * w2 + x[8], j3 * w3
    wd1 = (-g[0] - (w2 * hb3 - w3 * hb2)) / (j1 - jw)
    wd2 = (-g[1] - (w3 * hb1 - w1 * hb3)) / (j2 - jw)
    wd3 = -(w1 * hb2 - w2 * hb1) / j3
    # dq/dt = 1/2 q (x) (0, w)
    qd0 = -0.5 * (q1 * w1 + q2 * w2 + q3 * w3)
    qd1 = 0.5 * (q0 * w1 + q2 * w3 - q3 * w2)
    qd2 = 0.5 * (q0 * w2 + q3 * w1 - q1 * w3)
    qd3 = 0.5 * (q0 * w3 + q1 * w2 - q2 * w1)
    return ca.vertcat(qd0, qd1, qd2, qd3, wd1, wd2, wd3, g[0] - jw * wd1, g[1] - jw * wd2)


def _interval_function(key: NLPKey) -> ca.Function:
    """Scaled state at the end of one interval: F(xs, u, tau) with ``substeps`` RK4 steps."""
    xs = ca.SX.sym("xs", STATE_SIZE)
    u = ca.SX.sym("u", 2)
    tau = ca.SX.sym("tau")
    scale = ca.DM([1, 1, 1, 1, W_REF, W_REF, W_REF, key.max_wheel_momentum, key.max_wheel_momentum])
    g = key.max_torque * u
    h = T_REF * tau / (key.intervals * key.substeps)
    x = xs * scale
    for _ in range(key.substeps):
        k1 = _derivative(x, g, key)
        k2 = _derivative(x + 0.5 * h * k1, g, key)
        k3 = _derivative(x + 0.5 * h * k2, g, key)
        k4 = _derivative(x + h * k3, g, key)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        # the env renormalizes the quaternion after every RK4 step (rk4_finish)
        x = ca.vertcat(x[_Q] / ca.norm_2(x[_Q]), x[_Q.stop:])
    return ca.Function("interval", [xs, u, tau], [x / scale])


@functools.lru_cache(maxsize=8)
def build_nlp(key: NLPKey) -> tuple[ca.Function, dict[str, FloatArray]]:
    """IPOPT solver and variable bounds for ``key``; parameters p = (x0 scaled (9), q_f (4)).

    Variable vector z = [tau, X (9 (N+1), node-major), U (2 N, interval-major)].
    """
    n = key.intervals
    f = _interval_function(key).map(n, "serial")
    z = ca.SX.sym("z", 1 + STATE_SIZE * (n + 1) + 2 * n)
    p = ca.SX.sym("p", STATE_SIZE + 4)
    tau = z[0]
    xs = ca.reshape(z[1:1 + STATE_SIZE * (n + 1)], STATE_SIZE, n + 1)
    us = ca.reshape(z[1 + STATE_SIZE * (n + 1):], 2, n)
    ends = f(xs[:, :n], us, ca.repmat(tau, 1, n))
    defects = ca.reshape(ends - xs[:, 1:], -1, 1)
    qn = xs[0:4, n]
    qf = p[STATE_SIZE:]
    # vector part of q_f^* (x) q_N
    err = ca.vertcat(qf[0] * qn[1] - qf[1] * qn[0] - (qf[2] * qn[3] - qf[3] * qn[2]),
                     qf[0] * qn[2] - qf[2] * qn[0] - (qf[3] * qn[1] - qf[1] * qn[3]),
                     qf[0] * qn[3] - qf[3] * qn[0] - (qf[1] * qn[2] - qf[2] * qn[1]))
    if key.angle_tol > 0:
        # |vec(q_e)| = sin(angle / 2); rates scaled by W_REF
        terminal = ca.vertcat(ca.sumsqr(err) - math.sin(key.angle_tol / 2) ** 2,
                              ca.sumsqr(xs[4:7, n]) - (key.rate_tol / W_REF) ** 2)
    else:
        terminal = ca.vertcat(err, xs[4:6, n])
    g = ca.vertcat(xs[:, 0] - p[:STATE_SIZE], defects, terminal)
    opts: dict[str, Any] = {
        "ipopt.tol": key.tol, "ipopt.constr_viol_tol": key.tol, "ipopt.max_iter": key.max_iter,
        "ipopt.max_cpu_time": key.max_cpu_time, "ipopt.print_level": key.print_level, "print_time": False,
        "ipopt.mu_strategy": "adaptive", "ipopt.acceptable_iter": 0,  # never stop at the "acceptable" level
        "ipopt.sb": "yes",
    }
    solver = ca.nlpsol("min_time", "ipopt", {"x": z, "p": p, "f": tau, "g": g}, opts)
    lbz = np.full(z.shape[0], -np.inf)
    ubz = np.full(z.shape[0], np.inf)
    lbz[0], ubz[0] = 1e-3, 1e3
    nodes = slice(1, 1 + STATE_SIZE * (n + 1))
    lo, hi = lbz[nodes].reshape(n + 1, STATE_SIZE), ubz[nodes].reshape(n + 1, STATE_SIZE)
    lo[:, _Q], hi[:, _Q] = -1.0, 1.0
    # a small margin: the env stops a wheel at h_max inside an interval, the NLP only sees the nodes
    lo[:, _H], hi[:, _H] = -(1.0 - 1e-3), 1.0 - 1e-3
    lbz[nodes], ubz[nodes] = lo.reshape(-1), hi.reshape(-1)
    ctrl = slice(1 + STATE_SIZE * (n + 1), None)
    ulo, uhi = np.full((n, 2), -1.0), np.full((n, 2), 1.0)
    if not key.wheel2:
        ulo[:, 1] = uhi[:, 1] = 0.0
    lbz[ctrl], ubz[ctrl] = ulo.reshape(-1), uhi.reshape(-1)
    ng = g.shape[0]
    lbg = np.zeros(ng)
    if key.angle_tol > 0:
        lbg[-2:] = -np.inf
    return solver, {"lbx": lbz, "ubx": ubz, "lbg": lbg, "ubg": np.zeros(ng)}
