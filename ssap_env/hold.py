"""Success that lasts: the opt-in ``hold_time`` keyword's bookkeeping, shared by the single and the vector env.

With ``hold_time = T > 0`` s, success is declared (``info["is_success"]``, and the episode
terminates) only at a step end where the criterion (``success_angle_deg``, ``success_rate_deg_s``)
has held continuously for T: the criterion held at every step end since the first of its current
stretch, and T has passed since that first one. The physics, the observation and the reward
terms are the same as without it (the success bonus is paid at every step end inside the
criterion, so staying inside is rewarded). ``hold_time=0`` (the default, ``UnderactuatedPointing-v0``)
is the first step end inside the criterion.

A copy's held time (s) is NaN while the criterion does not hold, 0 at the first step end of a
stretch inside it (or at a reset inside it), and grows by the control period at each further step
end inside.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["check_hold_time", "start_hold", "advance_hold", "HOLD_INFO_KEYS"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
#: the keys ``hold_time > 0`` adds to ``info``: whether the criterion holds at this step end, for how long (s)
HOLD_INFO_KEYS = ("in_criterion", "held_s")


def check_hold_time(hold_time: object, time_limit: float) -> float:
    """The ``hold_time`` keyword in s: finite, >= 0 and below ``time_limit`` (else no episode could succeed)."""
    if isinstance(hold_time, bool) or not isinstance(hold_time, (int, float, np.integer, np.floating)):
        raise TypeError(f"hold_time must be a real number of seconds, got {hold_time!r}")
    t = float(hold_time)
    if not (math.isfinite(t) and 0.0 <= t < time_limit):
        raise ValueError(f"hold_time must be in [0, time_limit = {time_limit:g}) s, got {hold_time!r}")
    return t


def start_hold(held: FloatArray, inside: BoolArray) -> None:
    """In place, at a reset: 0 where the start is inside the criterion, NaN elsewhere."""
    held[:] = np.where(inside, 0.0, np.nan)


def advance_hold(held: FloatArray, inside: BoolArray, period: float, hold_time: float) -> BoolArray:
    """In place, after a step of ``period`` s: the held times; returns where success is declared."""
    held[:] = np.where(inside, np.where(np.isnan(held), 0.0, held + period), np.nan)
    # the held time is a sum of periods: allow its rounding (1e-9 of a period) at the boundary
    success: BoolArray = inside & (held >= hold_time - 1e-9 * period)
    return success
