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

from ssap_env.jit import kernel
from ssap_env.layout import REWARD_TERMS, STATE, T_ATT, T_EFF1, T_EFF2, T_HSAT, T_POINT, T_SUCCESS, T_TSAT, TERMS

__all__ = ["step_info", "single_step_info", "derived_row", "derived_buffers", "info_from_columns", "FLAG_KEYS",
           "DEGREE_KEYS", "VALUE_KEYS"]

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


@kernel(inline=True)
def derived_row(i: int, terms: NDArray[np.float64], clipped: NDArray[np.float64], steps: NDArray[np.int64],
                period: float, degrees: NDArray[np.float64], flags: NDArray[np.bool_], effort: NDArray[np.float64],
                time: NDArray[np.float64]) -> None:
    """Row ``i`` of the derived info columns (degrees, flags, effort, time); see :func:`step_info`.

    Rows of ``degrees``: DEGREE_KEYS' order; of ``flags``: FLAG_KEYS' order, then the clipped flag.
    """
    degrees[0, i] = terms[i, T_ATT] * _RAD_TO_DEG
    degrees[1, i] = terms[i, T_POINT] * _RAD_TO_DEG
    flags[0, i] = terms[i, T_SUCCESS] > 0.0
    flags[1, i] = terms[i, T_TSAT] > 0.0
    flags[2, i] = terms[i, T_HSAT] > 0.0
    flags[3, i] = clipped[i] > 0.0
    effort[i, 0] = terms[i, T_EFF1]
    effort[i, 1] = terms[i, T_EFF2]
    time[i] = steps[i] * period


@kernel
def _derived_columns(terms: NDArray[np.float64], clipped: NDArray[np.float64], steps: NDArray[np.int64],
                     period: float, degrees: NDArray[np.float64], flags: NDArray[np.bool_],
                     effort: NDArray[np.float64], time: NDArray[np.float64]) -> None:
    """The derived info columns in one pass over the rows (numpy's per-column passes cost ~80 us at 4096 copies)."""
    for i in range(terms.shape[0]):
        derived_row(i, terms, clipped, steps, period, degrees, flags, effort, time)


# the kernel above writes the keys in this order
assert list(DEGREE_KEYS.values()) == [T_ATT, T_POINT] and list(FLAG_KEYS.values()) == [T_SUCCESS, T_TSAT, T_HSAT]


def step_info(terms: NDArray[np.float64], clipped: NDArray[np.float64], steps: NDArray[np.int64],
              period: float) -> dict[str, Any]:
    """Info arrays over a batch: ``terms`` (N, TERM_SIZE), ``clipped`` (N,), ``steps`` (N,) taken, ``period`` in s.

    The value columns are views of ``terms``: the vector env hands a fresh ``terms`` to every step;
    the derived ones (degrees, flags, effort) are fresh arrays (contiguous rows of one block each).
    """
    degrees, flags, effort, time = derived_buffers(terms.shape[0])
    _derived_columns(terms, clipped, steps, period, degrees, flags, effort, time)
    return info_from_columns(terms, degrees, flags, effort, time)


def derived_buffers(n: int) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64],
                                      NDArray[np.float64]]:
    """Fresh (degrees, flags, effort, time) arrays for the derived columns of ``n`` rows (:func:`derived_row`)."""
    return np.empty((2, n)), np.empty((4, n), dtype=np.bool_), np.empty((n, 2)), np.empty(n)


def info_from_columns(terms: NDArray[np.float64], degrees: NDArray[np.float64], flags: NDArray[np.bool_],
                      effort: NDArray[np.float64], time: NDArray[np.float64]) -> dict[str, Any]:
    """The info dict over the terms and the derived columns written by :func:`derived_row` (views, no copies)."""
    info: dict[str, Any] = {"time": time}
    for k, key in enumerate(DEGREE_KEYS):
        info[key] = degrees[k]
    for k, key in enumerate(FLAG_KEYS):
        info[key] = flags[k]
    for key, col in VALUE_KEYS.items():
        info[key] = terms[:, col]
    info["action_clipped"] = flags[3]
    info["effort_abs"] = effort
    return info


def single_step_info(terms: NDArray[np.float64], clipped: bool, time: float, x: NDArray[np.float64]) -> dict[str, Any]:
    """The same keys for one env (``terms`` (TERM_SIZE,)) as Python scalars, with its true state ``x``."""
    t = terms.tolist()
    xc = x.copy()  # one fresh copy; the three entries are views of it
    info: dict[str, Any] = {"time": time, "attitude": xc[_ATTITUDE], "rates": xc[_RATES],
                            "wheel_momentum": xc[_WHEELS]}
    for key, col in _DEGREE_ITEMS:
        info[key] = t[col] * _RAD_TO_DEG
    for key, col in _FLAG_ITEMS:
        info[key] = t[col] > 0
    for key, col in _VALUE_ITEMS:
        info[key] = t[col]
    info["action_clipped"] = bool(clipped)
    info["effort_abs"] = np.array((t[T_EFF1], t[T_EFF2]))
    return info
