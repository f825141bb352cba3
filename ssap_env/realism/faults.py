"""Wheel faults: a torque-limit drop and a stuck wheel, each wheel its own, inside a time window of the episode.

The knobs are ``fault``, ``fault_wheel``, ``fault_window_s``, ``fault_torque_fraction`` and
``fault_duration_s`` of :class:`~ssap_env.realism.knobs.Realism`; each wheel's fault (kind, start, end,
torque fraction) is drawn into the realism row at reset.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ssap_env.dynamics import body_momentum
from ssap_env.jit import kernel
from ssap_env.layout import P_JINV, X_H, X_W
from ssap_env.realism.knobs import FAULTS, R_FEND, R_FFRAC, R_FKIND, R_FSTART

__all__ = ["FAULT_NONE", "FAULT_TORQUE_DROP", "FAULT_STUCK", "fault_active", "torque_drop", "stuck_wheel"]

FloatArray = NDArray[np.float64]
State9 = tuple[float, float, float, float, float, float, float, float, float]
#: kernel codes of :data:`~ssap_env.realism.knobs.FAULTS`
FAULT_NONE, FAULT_TORQUE_DROP, FAULT_STUCK = FAULTS["none"], FAULTS["torque_drop"], FAULTS["stuck"]


@kernel(inline=True)
def fault_active(r: FloatArray, t: float, i: int) -> bool:
    """Whether wheel ``i``'s fault is on at time ``t`` (s): start <= t < end."""
    return bool(r[R_FSTART + i] <= t < r[R_FEND + i])


@kernel(inline=True)
def torque_drop(gm1: float, gm2: float, gmax: float, r: FloatArray, fault1: bool, fault2: bool
                ) -> tuple[float, float]:
    """The wheels' torque limits (gm1, gm2) with each wheel's torque-drop fault applied."""
    if fault1 and int(r[R_FKIND]) == FAULT_TORQUE_DROP:
        gm1 = gmax * r[R_FFRAC]
    if fault2 and int(r[R_FKIND + 1]) == FAULT_TORQUE_DROP:
        gm2 = gmax * r[R_FFRAC + 1]
    return gm1, gm2


@kernel(inline=True)
def stuck_wheel(x: State9, e1: float, e2: float, g1: float, g2: float, t1: float, t2: float, j1: float, j2: float,
                j3: float, jw: float, p: FloatArray, r: FloatArray, fault1: bool, fault2: bool
                ) -> tuple[float, float, float, float]:
    """Net wheel torques (e1, e2) and motor torques (g1, g2) with each wheel's stuck-wheel fault: a stuck wheel
    keeps its speed relative to the body, so dh_i/dt = 0, which takes e_i = Jw (t_i - (w x H_B)_i) / J_i (the
    wheels' equations are separate, so both can be stuck at once)."""
    stuck1 = fault1 and int(r[R_FKIND]) == FAULT_STUCK
    stuck2 = fault2 and int(r[R_FKIND + 1]) == FAULT_STUCK
    if stuck1 or stuck2:
        w1, w2, w3 = x[X_W], x[X_W + 1], x[X_W + 2]
        hb1, hb2, hb3 = body_momentum(w1, w2, w3, x[X_H], x[X_H + 1], j1, j2, j3)
        if stuck1:
            e1 = jw * (t1 - (w2 * hb3 - w3 * hb2)) * p[P_JINV]
            g1 = e1
        if stuck2:
            e2 = jw * (t2 - (w3 * hb1 - w1 * hb3)) * p[P_JINV + 1]
            g2 = e2
    return e1, e2, g1, g2
