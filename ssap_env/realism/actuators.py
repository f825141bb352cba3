"""Wheel actuators: friction (Basilisk's reaction-wheel effector) and the motor's torque-speed limit.

The knobs are ``friction_coulomb_nm``, ``friction_viscous_nms_rad``, ``friction_linear_speed_rad_s``
and ``max_wheel_speed_rpm`` of :class:`~ssap_env.realism.knobs.Realism`. The motor torque noise
is drawn per integration step by :mod:`ssap_env.realism.runtime` and added by the kernel.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ssap_env.jit import kernel
from ssap_env.realism.knobs import R_CV, R_FC, R_IWMAX, R_WLC

__all__ = ["friction_torque", "wheel_friction", "back_emf_limits"]

FloatArray = NDArray[np.float64]


@kernel(inline=True)
def friction_torque(h: float, jw: float, fc: float, cv: float, w_lin: float) -> float:
    """Friction torque on a wheel of momentum h (relative to the body), N m; never adds energy.

    Basilisk's ``reactionWheelStateEffector`` form without Stribeck: f = -(f_c sgn(Omega) + c_v Omega),
    Omega = h / Jw, made linear through zero below |Omega| = ``w_lin`` (its ``omegaLimitCycle``)
    so that a wheel near rest does not chatter.
    """
    om = h / jw
    if abs(om) < w_lin:
        return -(fc + cv * w_lin) / w_lin * om
    s = 1.0 if om > 0.0 else -1.0
    return -(s * fc + cv * om)


@kernel(inline=True)
def wheel_friction(h1: float, h2: float, jw: float, r: FloatArray) -> tuple[float, float]:
    """Friction torques (f1, f2) on the two wheels from the realism row ``r``, N m."""
    fc, cv, wl = r[R_FC], r[R_CV], r[R_WLC]
    return friction_torque(h1, jw, fc, cv, wl), friction_torque(h2, jw, fc, cv, wl)


@kernel(inline=True)
def back_emf_limits(gm1: float, gm2: float, g1: float, g2: float, h1: float, h2: float, jw: float,
                    r: FloatArray) -> tuple[float, float]:
    """Torque limits (gm1, gm2) under back-EMF: the torque that speeds a wheel up falls linearly to 0 at its top
    speed (``max_wheel_speed_rpm``; none when the row's inverse top speed is 0)."""
    iw = r[R_IWMAX]
    if iw > 0.0:
        if g1 * h1 > 0.0:
            gm1 = gm1 * max(0.0, 1.0 - abs(h1 / jw) * iw)
        if g2 * h2 > 0.0:
            gm2 = gm2 * max(0.0, 1.0 - abs(h2 / jw) * iw)
    return gm1, gm2
