"""Wheel actuators: friction (Basilisk's reaction-wheel effector, per wheel) and the motor's torque-speed limit.

The knobs are ``friction_coulomb_nm``, ``friction_viscous_nms_rad``, ``friction_linear_speed_rad_s``,
``friction_static_nm``, ``friction_stribeck_speed_rad_s`` and ``max_wheel_speed_rpm`` of
:class:`~ssap_env.realism.knobs.Realism`, each one value or one per wheel. The motor torque noise
is drawn per integration step by :mod:`ssap_env.realism.runtime` and added by the kernel.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ssap_env.jit import kernel
from ssap_env.realism.knobs import R_BETA, R_CV, R_FC, R_FS, R_IWMAX, R_WLC

__all__ = ["friction_torque", "stribeck_force", "wheel_friction", "back_emf_limits"]

FloatArray = NDArray[np.float64]
SQRT_2E = math.sqrt(2.0 * math.exp(1.0))
SQRT_2 = math.sqrt(2.0)


@kernel(inline=True)
def stribeck_force(om: float, fc: float, cv: float, fs: float, beta: float) -> float:
    """Basilisk's Stribeck friction force at wheel speed ``om`` (rad/s), N m: a hump of height f_s - f_c at
    |om| = beta on a smoothed Coulomb term and the viscous one, in Basilisk's order of operations."""
    x = om / beta
    return (SQRT_2E * (fs - fc) * math.exp(-x * x / 2.0) * om / (beta * SQRT_2) + fc * math.tanh(om * 10.0 / beta)
            + cv * om)


@kernel(inline=True)
def friction_torque(h: float, h_start: float, jw: float, fc: float, cv: float, w_lin: float, fs: float, beta: float,
                    latch: float) -> tuple[float, float]:
    """Friction torque on a wheel of momentum h (relative to the body) at one RK4 stage, N m, and the wheel's
    Stribeck latch after the stage (1.0: on); never adds energy.

    Basilisk ``reactionWheelStateEffector::updateContributions`` (lines 200-230 at AVSLab/basilisk babdff7a6;
    ``omegaBefore`` from ``ConfigureRWRequests``, line 545), per wheel, at every stage:

    * Stribeck latch (``frictionStribeck``; ``latch`` is its value before the stage): set when
      |Omega| < 0.1 ``w_lin`` and beta > 0; kept only while sgn(Omega) - sgn(Omega - Omega_start)
      is not +-2, i.e. cleared once the wheel slows towards rest (Omega_start: its speed at the
      step's start, Basilisk's ``omegaBefore``); always clear for beta <= 0.
    * latched: f = :func:`stribeck_force`; otherwise f = f_c sgn(Omega) + c_v Omega.
    * below |Omega| = ``w_lin`` (``omegaLimitCycle``): f = f(w_lin) Omega / w_lin, the branch's
      value at the band's edge, linear through zero, so that a wheel near rest does not chatter.

    Returns (-f, latch) with Omega = h / jw.
    """
    om = h / jw
    if beta > 0.0:
        if abs(om) < 0.1 * w_lin:
            latch = 1.0
        s_om = 1 if om > 0.0 else (-1 if om < 0.0 else 0)
        s_dot = 1 if h > h_start else (-1 if h < h_start else 0)  # the sign of Omega - Omega_start (jw > 0)
        if not (latch == 1.0 and abs(s_om - s_dot) < 2):
            latch = 0.0
        if latch == 1.0:
            if abs(om) < w_lin:
                return -(stribeck_force(w_lin, fc, cv, fs, beta) / w_lin * om), latch
            return -stribeck_force(om, fc, cv, fs, beta), latch
    if abs(om) < w_lin:
        return -(fc + cv * w_lin) / w_lin * om, 0.0
    s = 1.0 if om > 0.0 else -1.0
    return -(s * fc + cv * om), 0.0


@kernel(inline=True)
def wheel_friction(h1: float, h2: float, h1_start: float, h2_start: float, jw: float, r: FloatArray, latch1: float,
                   latch2: float) -> tuple[float, float, float, float]:
    """Friction torques (f1, f2) on the two wheels from their knobs in the realism row ``r``, N m, and their
    Stribeck latches after the stage. (h1_start, h2_start): the wheel momenta at the step's start."""
    f1, latch1 = friction_torque(h1, h1_start, jw, r[R_FC], r[R_CV], r[R_WLC], r[R_FS], r[R_BETA], latch1)
    f2, latch2 = friction_torque(h2, h2_start, jw, r[R_FC + 1], r[R_CV + 1], r[R_WLC + 1], r[R_FS + 1], r[R_BETA + 1],
                                 latch2)
    return f1, f2, latch1, latch2


@kernel(inline=True)
def back_emf_limits(gm1: float, gm2: float, g1: float, g2: float, h1: float, h2: float, jw: float,
                    r: FloatArray) -> tuple[float, float]:
    """Torque limits (gm1, gm2) under back-EMF: the torque that speeds a wheel up falls linearly to 0 at its top
    speed (``max_wheel_speed_rpm``; none for a wheel whose inverse top speed in the row is 0)."""
    iw1, iw2 = r[R_IWMAX], r[R_IWMAX + 1]
    if iw1 > 0.0 and g1 * h1 > 0.0:
        gm1 = gm1 * max(0.0, 1.0 - abs(h1 / jw) * iw1)
    if iw2 > 0.0 and g2 * h2 > 0.0:
        gm2 = gm2 * max(0.0, 1.0 - abs(h2 / jw) * iw2)
    return gm1, gm2
