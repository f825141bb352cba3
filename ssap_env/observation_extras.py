"""Opt-in observation entries a flight computer has: the ``observation_extras`` keyword.

Appended, in the order of :data:`EXTRAS`, after the entries of the ``observation`` layout
(``"standard"`` or ``"precision"``), and computed from what that observation is built from: the
true state on the ideal path, the *measured* one (star tracker, tachometers) under realism, and
the J and |H| the observation shows (the nominal ones under ``parameter_knowledge="nominal"``).

* ``rate_estimate``: the body rate implied by the wheel momenta and the known |H|, the way the
  analytic law sees it: H_B = J w + S h with H_B = H0 (direction of H in body axes), so
  w_est = J^-1 (H0 C_BI o3 - S h). It never reads the gyro: its error is the attitude's and the
  knowledge's (a wrong H0 or J biases it), never the gyro's noise, bias or drift.
* ``last_command``: the action of the previous step as applied (clipped to [-1, 1]); 0 after a
  reset. It tells a memoryless network what is still in a command delay line.

The base entries are written by the compiled kernels; these are a NumPy pass after them
(:class:`ObservationExtras`), called by both paths (:mod:`ssap_env.ideal_path`,
:mod:`ssap_env.realism.runtime`) for the single and the vector env alike.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ssap_env.attitude import dcm_from_quat
from ssap_env.layout import (
    K_CIN,
    K_JSHOWN,
    K_POBS,
    K_WSCALE,
    OBSERVATIONS,
    P_HMAX,
    PRECISION_RATE_FLOOR,
    STATE,
    Field,
    Layout,
)

__all__ = ["EXTRAS", "check_observation_extras", "observation_layout", "ObservationExtras", "symlog"]

FloatArray = NDArray[np.float64]

#: every optional entry, in the order they are appended
EXTRAS = Layout("observation extras", [
    Field("rate_estimate", 3, "body rate implied by the wheel momenta and the known |H|: J^-1 (H0 C_BI o3 - S h), "
                              "with the attitude, J and H0 the observation shows (no gyro)",
          "symlog(x; 1e-5 rad/s, w_scale)", -1.0, 1.0),
    Field("last_command", 2, "the previous step's action as applied (clipped to [-1, 1]; 0 after a reset)", "none",
          -1.0, 1.0),
])


def check_observation_extras(value: object) -> tuple[str, ...]:
    """The ``observation_extras`` keyword as a tuple in :data:`EXTRAS` order: None or () for none, one name, or a
    sequence of distinct names; anything else raises naming the allowed ones."""
    allowed = EXTRAS.names
    if value is None:
        return ()
    names = [value] if isinstance(value, str) else value
    if not isinstance(names, Sequence) or not all(isinstance(n, str) for n in names):
        raise TypeError(f"observation_extras must be a name or a sequence of names among {list(allowed)}, "
                        f"got {value!r}")
    unknown = [n for n in names if n not in allowed]
    if unknown:
        raise ValueError(f"observation_extras must be among {list(allowed)}, got {unknown[0]!r}")
    if len(set(names)) != len(names):
        raise ValueError(f"observation_extras names each entry at most once, got {list(names)!r}")
    return tuple(n for n in allowed if n in names)


@functools.cache
def observation_layout(observation: str, extras: tuple[str, ...] = ()) -> Layout:
    """The layout of ``observation`` (:data:`ssap_env.layout.OBSERVATIONS`) with the ``extras`` appended."""
    base = OBSERVATIONS[observation]
    if not extras:
        return base
    return Layout(f"{base.title} + {' + '.join(extras)}", [*base.fields, *(EXTRAS.field(n) for n in extras)],
                  doc=base.doc)


def symlog(v: FloatArray, floor: float, x_max: FloatArray) -> FloatArray:
    """sign(v) min(1, ln(1 + |v| / floor) / ln(1 + x_max / floor)), batched (the kernels' ``_symlog``)."""
    m = np.minimum(1.0, np.log1p(np.abs(v) / floor) / np.log1p(x_max / floor))
    out: FloatArray = np.where(v >= 0.0, m, -m)
    return out


class ObservationExtras:
    """Writes the ``extras`` entries into columns ``start:`` of an observation batch."""

    def __init__(self, extras: tuple[str, ...], start: int) -> None:
        self.extras = extras
        self.start = start

    def __bool__(self) -> bool:
        return bool(self.extras)

    def fill(self, obs: NDArray[np.float32], idx: NDArray[np.intp] | None, seen: FloatArray, p: FloatArray,
             task: FloatArray, last_action: FloatArray | None) -> None:
        """Rows ``idx`` (all when None) of ``obs`` from the states the observation was built from (``seen``), the
        parameter and task rows, and the applied actions (None: a reset, the last command is 0)."""
        sel = slice(None) if idx is None else idx
        x, pp, tk = seen[sel], p[sel], task[sel]
        at = self.start
        for name in self.extras:
            if name == "rate_estimate":
                c_nb = dcm_from_quat(x[:, STATE["attitude"]])
                # direction of H in body axes: row 3 of C_IB = C_IN C_NB, i.e. C_NB^T (row 3 of C_IN)
                h_dir = np.einsum("nji,nj->ni", c_nb, tk[:, K_CIN + 6:K_CIN + 9])
                hb = (tk[:, K_POBS + 3] * pp[:, P_HMAX])[:, None] * h_dir
                hb[:, 0:2] -= x[:, STATE["wheel_momentum"]]
                w = hb / tk[:, K_JSHOWN:K_JSHOWN + 3]
                obs[sel, at:at + 3] = symlog(w, PRECISION_RATE_FLOOR, tk[:, K_WSCALE, None])
                at += 3
            else:  # last_command
                obs[sel, at:at + 2] = 0.0 if last_action is None else np.clip(last_action[sel], -1.0, 1.0)
                at += 2
