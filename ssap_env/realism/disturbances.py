"""Disturbance torques on the body: constant body-fixed and inertial torques, gravity gradient.

The knobs are ``external_torque_body_nm``, ``external_torque_inertial_nm`` and the orbit of
``gravity_gradient_altitude_km`` (:class:`~ssap_env.realism.knobs.Realism`). A new disturbance is
its knob (with its entry of :data:`~ssap_env.realism.knobs.REALISM`) and its term in
:func:`external_torque` (docs/extending.md).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ssap_env.jit import kernel
from ssap_env.layout import X_Q
from ssap_env.realism.knobs import R_GG, R_OAXES, R_OPHASE, R_ORATE, R_TB, R_TN

__all__ = ["external_torque"]

FloatArray = NDArray[np.float64]
State9 = tuple[float, float, float, float, float, float, float, float, float]


@kernel(inline=True)
def external_torque(x: State9, t: float, r: FloatArray, j1: float, j2: float, j3: float) -> tuple[float, float, float]:
    """External torque on the body at state ``x`` and time ``t``, body components, N m: the sum of every
    disturbance of the realism row ``r`` (a new disturbance adds its term here)."""
    q0, q1, q2, q3 = x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3]
    # C_NB entries; body components of an inertial vector are C_NB^T v_N
    n00 = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
    n01 = 2.0 * (q1 * q2 - q0 * q3)
    n02 = 2.0 * (q1 * q3 + q0 * q2)
    n10 = 2.0 * (q1 * q2 + q0 * q3)
    n11 = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3
    n12 = 2.0 * (q2 * q3 - q0 * q1)
    n20 = 2.0 * (q1 * q3 - q0 * q2)
    n21 = 2.0 * (q2 * q3 + q0 * q1)
    n22 = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
    a0, a1, a2 = r[R_TN], r[R_TN + 1], r[R_TN + 2]
    t1 = r[R_TB] + n00 * a0 + n10 * a1 + n20 * a2
    t2 = r[R_TB + 1] + n01 * a0 + n11 * a1 + n21 * a2
    t3 = r[R_TB + 2] + n02 * a0 + n12 * a1 + n22 * a2
    k = r[R_GG]
    if k > 0.0:
        u = r[R_OPHASE] + r[R_ORATE] * t
        cu, su = math.cos(u), math.sin(u)
        o = R_OAXES
        p0 = cu * r[o] + su * r[o + 3]
        p1 = cu * r[o + 1] + su * r[o + 4]
        p2 = cu * r[o + 2] + su * r[o + 5]
        b0 = n00 * p0 + n10 * p1 + n20 * p2
        b1 = n01 * p0 + n11 * p1 + n21 * p2
        b2 = n02 * p0 + n12 * p1 + n22 * p2
        # 3 n^2 r_B x (J r_B), r_B the unit radius vector in body components
        t1 += k * (b1 * j3 * b2 - b2 * j2 * b1)
        t2 += k * (b2 * j1 * b0 - b0 * j3 * b2)
        t3 += k * (b0 * j2 * b1 - b1 * j1 * b0)
    return t1, t2, t3
