"""The ``info`` of a step, built from the kernel's terms: one builder for the single and the vector env.

The vector env's ``info`` holds arrays over the copies; the single env's the same keys as
Python scalars (bools and floats, which torchrl and JSON loggers expect), plus the true
state. Every key is listed once below.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.layout import REWARD_TERMS, STATE, T_ATT, T_EFF1, T_EFF2, T_HSAT, T_POINT, T_SUCCESS, T_TSAT, TERMS

__all__ = ["step_info", "single_step_info", "FLAG_KEYS", "DEGREE_KEYS", "VALUE_KEYS"]

#: True where the term is positive
FLAG_KEYS = {"is_success": T_SUCCESS, "torque_limited": T_TSAT, "momentum_limited": T_HSAT}
#: angles reported in degrees
DEGREE_KEYS = {"attitude_error_deg": T_ATT, "pointing_error_deg": T_POINT}
#: terms reported as they are (SI: the errors in rad, the rate in rad/s, for evaluations in full precision)
VALUE_KEYS = {name: TERMS.at(name) for name in (*REWARD_TERMS, "attitude_error", "pointing_error", "rate_norm",
                                                  "effort_sq")}
_EFFORT = [T_EFF1, T_EFF2]
# the single env builds its info on every step: plain Python lookups, no numpy scalars
_DEGREE_ITEMS = tuple(DEGREE_KEYS.items())
_FLAG_ITEMS = tuple(FLAG_KEYS.items())
_VALUE_ITEMS = tuple(VALUE_KEYS.items())
_RAD_TO_DEG = 180.0 / math.pi  # x * _RAD_TO_DEG is np.degrees(x), bit for bit
_ATTITUDE, _RATES, _WHEELS = STATE["attitude"], STATE["rates"], STATE["wheel_momentum"]


def step_info(terms: NDArray[np.float64], clipped: NDArray[np.float64], time: Any) -> dict[str, Any]:
    """Info arrays over a batch: ``terms`` (N, TERM_SIZE), ``clipped`` (N,), ``time`` (N,) in s.

    The value columns are views of ``terms``: the vector env hands a fresh ``terms`` to every step.
    """
    info: dict[str, Any] = {"time": time}
    for key, col in DEGREE_KEYS.items():
        info[key] = np.degrees(terms[:, col])
    for key, col in FLAG_KEYS.items():
        info[key] = terms[:, col] > 0
    for key, col in VALUE_KEYS.items():
        info[key] = terms[:, col]
    info["action_clipped"] = clipped > 0
    info["effort_abs"] = terms[:, _EFFORT]
    return info


def single_step_info(terms: NDArray[np.float64], clipped: bool, time: float, x: NDArray[np.float64]) -> dict[str, Any]:
    """The same keys for one env (``terms`` (TERM_SIZE,)) as Python scalars, with its true state ``x``."""
    t = terms.tolist()
    info: dict[str, Any] = {"time": time, "attitude": x[_ATTITUDE].copy(), "rates": x[_RATES].copy(),
                            "wheel_momentum": x[_WHEELS].copy()}
    for key, col in _DEGREE_ITEMS:
        info[key] = t[col] * _RAD_TO_DEG
    for key, col in _FLAG_ITEMS:
        info[key] = t[col] > 0
    for key, col in _VALUE_ITEMS:
        info[key] = t[col]
    info["action_clipped"] = bool(clipped)
    info["effort_abs"] = np.array((t[T_EFF1], t[T_EFF2]))
    return info
