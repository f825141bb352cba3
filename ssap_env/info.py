"""The ``info`` of a step, built from the kernel's terms: one builder for the single and the vector env.

The vector env's ``info`` holds arrays over the copies; the single env's the same keys as
Python scalars (bools and floats, which torchrl and JSON loggers expect), plus the true
state. Every key is listed once below.
"""

from __future__ import annotations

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


def step_info(terms: NDArray[np.float64], clipped: NDArray[np.float64], time: Any) -> dict[str, Any]:
    """Info arrays over a batch: ``terms`` (N, TERM_SIZE), ``clipped`` (N,), ``time`` (N,) in s."""
    info: dict[str, Any] = {"time": time}
    for key, col in DEGREE_KEYS.items():
        info[key] = np.degrees(terms[:, col])
    for key, col in FLAG_KEYS.items():
        info[key] = terms[:, col] > 0
    for key, col in VALUE_KEYS.items():
        info[key] = terms[:, col].copy()
    info["action_clipped"] = clipped > 0
    info["effort_abs"] = terms[:, _EFFORT]
    return info


def single_step_info(terms: NDArray[np.float64], clipped: bool, time: float, x: NDArray[np.float64]) -> dict[str, Any]:
    """The same keys for one env (``terms`` (TERM_SIZE,)) as Python scalars, with its true state ``x``."""
    info: dict[str, Any] = {
        "time": time,
        "attitude": x[STATE["attitude"]].copy(),
        "rates": x[STATE["rates"]].copy(),
        "wheel_momentum": x[STATE["wheel_momentum"]].copy(),
    }
    for key, col in DEGREE_KEYS.items():
        info[key] = float(np.degrees(terms[col]))
    for key, col in FLAG_KEYS.items():
        info[key] = bool(terms[col] > 0)
    for key, col in VALUE_KEYS.items():
        info[key] = float(terms[col])
    info["action_clipped"] = bool(clipped)
    info["effort_abs"] = terms[_EFFORT]
    return info
