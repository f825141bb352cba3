"""Wheel faults: a torque-limit drop and a stuck wheel, inside a time window of the episode.

The knobs are ``fault``, ``fault_wheel``, ``fault_window_s`` and ``fault_torque_fraction`` of
:class:`~ssap_env.realism.knobs.Realism`; the window is drawn into the realism row at reset.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ssap_env.dynamics import body_momentum
from ssap_env.jit import kernel
from ssap_env.layout import P_JINV, X_H, X_W
from ssap_env.realism.knobs import FAULTS, R_FEND, R_FFRAC, R_FKIND, R_FSTART, R_FWHEEL

__all__ = ["FAULT_NONE", "FAULT_TORQUE_DROP", "FAULT_STUCK", "fault_active", "torque_drop", "stuck_wheel"]

FloatArray = NDArray[np.float64]
State9 = tuple[float, float, float, float, float, float, float, float, float]
#: kernel codes of :data:`~ssap_env.realism.knobs.FAULTS`
FAULT_NONE, FAULT_TORQUE_DROP, FAULT_STUCK = FAULTS["none"], FAULTS["torque_drop"], FAULTS["stuck"]


@kernel(inline=True)
def fault_active(r: FloatArray, t: float) -> bool:
    """Whether the episode's fault is on at time ``t`` (s): start <= t < end."""
    return bool(r[R_FSTART] <= t < r[R_FEND])


@kernel(inline=True)
def torque_drop(gm1: float, gm2: float, gmax: float, r: FloatArray, fault: bool) -> tuple[float, float]:
    """The wheels' torque limits (gm1, gm2) with a torque-drop fault applied to the faulty wheel."""
    if fault and int(r[R_FKIND]) == FAULT_TORQUE_DROP:
        if int(r[R_FWHEEL]) == 0:
            gm1 = gmax * r[R_FFRAC]
        else:
            gm2 = gmax * r[R_FFRAC]
    return gm1, gm2


@kernel(inline=True)
def stuck_wheel(x: State9, e1: float, e2: float, g1: float, g2: float, t1: float, t2: float, j1: float, j2: float,
                j3: float, jw: float, p: FloatArray, r: FloatArray, fault: bool) -> tuple[float, float, float, float]:
    """Net wheel torques (e1, e2) and motor torques (g1, g2) with a stuck-wheel fault: the faulty wheel keeps its
    speed relative to the body, so dh_i/dt = 0, which takes e_i = Jw (t_i - (w x H_B)_i) / J_i."""
    if fault and int(r[R_FKIND]) == FAULT_STUCK:
        w1, w2, w3 = x[X_W], x[X_W + 1], x[X_W + 2]
        hb1, hb2, hb3 = body_momentum(w1, w2, w3, x[X_H], x[X_H + 1], j1, j2, j3)
        if int(r[R_FWHEEL]) == 0:
            e1 = jw * (t1 - (w2 * hb3 - w3 * hb2)) * p[P_JINV]
            g1 = e1
        else:
            e2 = jw * (t2 - (w3 * hb1 - w1 * hb3)) * p[P_JINV + 1]
            g2 = e2
    return e1, e2, g1, g2
