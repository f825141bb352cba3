"""The ``increment_linear`` keyword: a linear share under the increment mode's cube.

An ``"increment"`` action a moves a wheel by s(a) g_max (2 tau_h + dt), with

    s(a) = (1 - c) a^3 + c a,    c = ``increment_linear`` in [0, 1].

c = 0 is the cube, the published mode: its fine steps near a = 0 are what the paper's
0.01 deg/s needs, but its slope 3 a^2 vanishes at a = 0, so near the target a policy's
small outputs barely move the wheels and a policy gradient barely sees them (docs/realism.md,
"Why they park"). c > 0 keeps a slope of c there. s is odd, increasing and s(+-1) = +-1, so
a = +-1 is still full scale.

The kernels apply the cube; the env passes them cbrt(s(a)) instead of a, so one kernel serves
every c. Pure functions on arrays; the env classes call :func:`shape_increment`, policies that
compute a wheel-momentum change (the analytic law) call :func:`increment_action`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["check_increment_linear", "shape_increment", "increment_action"]

FloatArray = NDArray[np.float64]


def check_increment_linear(value: object, action_mode: str) -> float:
    """``increment_linear`` as a float in [0, 1]; nonzero only with ``action_mode="increment"``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"increment_linear must be a real number in [0, 1], got {value!r}")
    c = float(value)
    if not (np.isfinite(c) and 0.0 <= c <= 1.0):
        raise ValueError(f"increment_linear must be in [0, 1], got {value!r}")
    if c != 0.0 and action_mode != "increment":
        raise ValueError(f"increment_linear applies to action_mode='increment' only (the env has "
                         f"action_mode={action_mode!r}); got increment_linear={value!r}")
    return c


def shape_increment(actions: FloatArray, linear: float) -> FloatArray:
    """The actions the cube kernels take for env actions ``actions`` (any shape): cbrt(s(a)).

    Entries outside [-1, 1] (and NaN) pass unchanged, so that the kernel clips and flags them as
    it does for every mode (s(+-1) = +-1: a clipped action is full scale either way).
    """
    a = np.asarray(actions, dtype=np.float64)
    if linear == 0.0:
        return a
    inside = np.abs(a) <= 1.0
    b = np.where(inside, a, 0.0)
    return np.where(inside, np.cbrt((1.0 - linear) * b * b * b + linear * b), a)


def increment_action(cubed: FloatArray, linear: float) -> FloatArray:
    """The action a in [-1, 1] with s(a) = ``cubed`` clipped to [-1, 1] (the inverse of s).

    ``cubed`` is the wheel-momentum change as a share of g_max (2 tau_h + dt): what the cube
    mode's action a0 gives as a0^3. s is strictly increasing, so the cubic has one real root,
    found by Cardano's formula (c > 0: depressed cubic x^3 + p x - q = 0 with p > 0).
    """
    y = np.clip(np.asarray(cubed, dtype=np.float64), -1.0, 1.0)
    if linear == 0.0:
        return np.cbrt(y)
    if linear == 1.0:
        return y
    p = linear / (1.0 - linear)
    q = y / (1.0 - linear)
    # x = cbrt(q/2 + r) + cbrt(q/2 - r), r = sqrt(q^2/4 + p^3/27); the second term written as
    # -(p/3) / cbrt(q/2 + r) where that avoids the cancellation of two nearly equal terms
    r = np.sqrt(0.25 * q * q + p * p * p / 27.0)
    half = 0.5 * np.abs(q)
    u = np.cbrt(half + r)
    x = u - (p / 3.0) / u
    x = x - (x * x * x + p * x - 2.0 * half) / (3.0 * x * x + p)  # one Newton step: full precision at small q
    # full scale exactly (s(+-1) = +-1), whatever the last bit of the root
    return np.where(np.abs(y) == 1.0, y, np.clip(np.copysign(x, q), -1.0, 1.0))
