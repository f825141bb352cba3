"""Success that lasts: the opt-in ``hold_time`` keyword's bookkeeping, shared by the single and the vector env.

With ``hold_time = T > 0`` s, success is declared (``info["is_success"]``, and the episode
terminates) only at a step end where the criterion (``success_angle_deg``, ``success_rate_deg_s``)
has held continuously for T: the criterion held at every step end since the first of its current
stretch, and T has passed since that first one. The physics, the observation and the reward
terms are the same as without it. ``hold_time=0`` (the default, ``UnderactuatedPointing-v0``)
is the first step end inside the criterion.

Where the success bonus is paid under ``hold_time > 0`` is the opt-in ``hold_bonus`` keyword:
``"every"`` (the default) pays it at every step end inside the criterion, as the kernel computes
it; that pays for brushing the criterion's edge (leaving before T and coming back collects the
bonus again and again, while holding for T ends the episode). ``"declared"`` pays it once, at the
step end that declares the success (the criterion held for T), and nothing at the others inside:
:func:`pay_bonus_when_declared`, applied to the kernel's terms after the step (``reward`` and
``reward_success``; ``is_success`` and every other term are untouched). With ``hold_time=0`` the two
are the same (success is the first step end inside, and it ends the episode).

A copy's held time (s) is NaN while the criterion does not hold, 0 at the first step end of a
stretch inside it (or at a reset inside it), and grows by the control period at each further step
end inside.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ssap_env.layout import T_R_SUCCESS, T_REWARD

__all__ = ["check_hold_time", "check_hold_bonus", "start_hold", "advance_hold", "pay_bonus_when_declared",
           "HOLD_BONUS_MODES", "HOLD_INFO_KEYS"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
#: the keys ``hold_time > 0`` adds to ``info``: whether the criterion holds at this step end, for how long (s)
HOLD_INFO_KEYS = ("in_criterion", "held_s")
#: the ``hold_bonus`` keyword's values: the success bonus at every step end inside the criterion (the kernel's),
#: or once, at the declared (held) success
HOLD_BONUS_MODES = ("every", "declared")


def check_hold_time(hold_time: object, time_limit: float) -> float:
    """The ``hold_time`` keyword in s: finite, >= 0 and below ``time_limit`` (else no episode could succeed)."""
    if isinstance(hold_time, bool) or not isinstance(hold_time, (int, float, np.integer, np.floating)):
        raise TypeError(f"hold_time must be a real number of seconds, got {hold_time!r}")
    t = float(hold_time)
    if not (math.isfinite(t) and 0.0 <= t < time_limit):
        raise ValueError(f"hold_time must be in [0, time_limit = {time_limit:g}) s, got {hold_time!r}")
    return t


def check_hold_bonus(hold_bonus: object) -> str:
    """The ``hold_bonus`` keyword: one of :data:`HOLD_BONUS_MODES`."""
    if not isinstance(hold_bonus, str) or hold_bonus not in HOLD_BONUS_MODES:
        allowed = ", ".join(repr(m) for m in HOLD_BONUS_MODES)
        raise ValueError(f"hold_bonus must be one of {allowed}, got {hold_bonus!r}")
    return hold_bonus


def start_hold(held: FloatArray, inside: BoolArray) -> None:
    """In place, at a reset: 0 where the start is inside the criterion, NaN elsewhere."""
    held[:] = np.where(inside, 0.0, np.nan)


def advance_hold(held: FloatArray, inside: BoolArray, period: float, hold_time: float) -> BoolArray:
    """In place, after a step of ``period`` s: the held times; returns where success is declared."""
    held[:] = np.where(inside, np.where(np.isnan(held), 0.0, held + period), np.nan)
    # the held time is a sum of periods: allow its rounding (1e-9 of a period) at the boundary
    success: BoolArray = inside & (held >= hold_time - 1e-9 * period)
    return success


def pay_bonus_when_declared(terms: FloatArray, success: BoolArray, bonus: float) -> None:
    """In place, after a step: the success bonus only where success is declared (``hold_bonus="declared"``).

    ``terms`` are the kernel's rows (one per copy), which paid ``bonus`` at every step end inside the
    criterion; their reward and ``reward_success`` become ``bonus`` where ``success``, 0 elsewhere.
    """
    paid = np.where(success, bonus, 0.0)
    terms[:, T_REWARD] += paid - terms[:, T_R_SUCCESS]
    terms[:, T_R_SUCCESS] = paid
