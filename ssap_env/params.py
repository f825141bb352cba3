"""Physical parameters of the spacecraft, its two reaction wheels and the integrator.

Conventions (stated once for the whole package):

* SI units and radians everywhere inside; degrees only at the user-facing edges
  (names ending in ``_deg``).
* Body frame B: principal axes of inertia e1, e2, e3. The two working wheels spin
  about e1 and e2; the failed wheel is the one about e3 (wheel-axis matrix
  ``S = [e1 e2]``, shape 3x2).
* ``h`` is the wheel momentum *relative to the body*, ``h_i = Jw * Omega_i``.
* The motor torque ``g`` acts on the wheel: ``d/dt(h_i + Jw w_i) = g_i``; the body
  feels ``-g_i`` about ``e_i``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.layout import N_PARAMS, PARAMS

__all__ = ["SpacecraftParams", "PARAM_INDEX", "N_PARAMS"]

#: Column of each quantity in the packed float64 parameter row (layout: :data:`ssap_env.layout.PARAMS`).
PARAM_INDEX = {name: PARAMS.at(name) for name in PARAMS.names}


def _check_positive_finite(name: str, value: float, upper: float | None = None, why: str = "") -> None:
    if not (isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)):
        raise TypeError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")
    reason = f" ({why})" if why else ""
    if not math.isfinite(value) or value <= 0.0:
        rng = f"(0, {upper:g}]" if upper is not None else "(0, inf)"
        raise ValueError(f"{name} must be finite and in {rng}{reason}, got {value!r}")
    if upper is not None and value > upper:
        raise ValueError(f"{name} must be in (0, {upper:g}]{reason}, got {value!r}")


@dataclass(frozen=True)
class SpacecraftParams:
    """Rigid spacecraft with two working reaction wheels (body e1, e2; e3 has failed).

    Defaults are the paper's Section 4 (Avanzini et al. 2022).

    Attributes:
        inertia: principal moments (J1, J2, J3) in kg m^2, *total* inertia with the
            wheels at rest (the paper's J). Each must be positive, finite and obey the
            triangle inequality J_i <= J_j + J_k of a real rigid body.
        wheel_inertia: wheel spin inertia Jw in kg m^2; 0 < Jw <= 0.05 min(J1, J2)
            (a wheel is a small part of the spacecraft).
        max_torque: motor torque limit g_max in N m (each wheel).
        max_wheel_momentum: wheel momentum limit h_max in N m s (each wheel); the
            wheel speed is h / Jw, so the default 2 N m s is 2,000 rad/s = 19,100 rpm at
            Jw = 0.001 kg m^2 (H0 = 0.85 N m s held by one wheel alone is 8,100 rpm). The
            paper has no momentum limit; 2 N m s is above anything its runs reach: the
            analytic controller peaks at about 1.1 N m s in the nominal campaign and
            1.5 N m s with H0 + 50 % (``python -m baselines.montecarlo.paper --table1`` prints the
            peaks), while faster policies (the residual agent, the minimum-time
            maneuvers) use up to the limit.
        wheel_time_constant: wheel servo time constant tau_h in s (paper Eq. 22).
        residual_momentum: magnitude H0 of the total angular momentum, N m s; must be
            below h_max (one wheel has to be able to store all of it at rest).
        integration_step: largest RK4 step in s (the paper's 50 ms maximum step);
            at most tau_h / 2 so that the wheel servo pole is resolved.
    """

    inertia: tuple[float, float, float] = (10.0, 9.0, 8.0)
    wheel_inertia: float = 1.0e-3
    max_torque: float = 0.05
    max_wheel_momentum: float = 2.0
    wheel_time_constant: float = 0.2
    residual_momentum: float = 0.85
    integration_step: float = 0.05
    _row: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        given = self.inertia
        if not isinstance(given, (tuple, list, np.ndarray)) or len(given) != 3:
            raise ValueError(f"inertia must be three principal moments (J1, J2, J3) in kg m^2, got {given!r}")
        inertia = (float(given[0]), float(given[1]), float(given[2]))
        for i, v in enumerate(inertia):
            _check_positive_finite(f"inertia[{i}]", v)
        for i in range(3):
            others = sum(inertia) - inertia[i]
            if inertia[i] > others:
                raise ValueError(
                    f"inertia {inertia} is not a rigid body: J{i + 1} = {inertia[i]:g} exceeds the sum of the "
                    f"other two ({others:g}); allowed range J{i + 1} <= J_j + J_k"
                )
        object.__setattr__(self, "inertia", inertia)
        jw_max = 0.05 * min(inertia[0], inertia[1])
        _check_positive_finite("wheel_inertia", self.wheel_inertia, jw_max,
                               "at most 5 % of min(J1, J2): the model treats the wheels as small against the body")
        _check_positive_finite("max_torque", self.max_torque)
        _check_positive_finite("max_wheel_momentum", self.max_wheel_momentum)
        _check_positive_finite("wheel_time_constant", self.wheel_time_constant)
        _check_positive_finite("residual_momentum", self.residual_momentum)
        if self.residual_momentum >= self.max_wheel_momentum:
            raise ValueError(
                f"residual_momentum must be below max_wheel_momentum = {self.max_wheel_momentum:g} N m s "
                f"(one wheel must store it at rest), got {self.residual_momentum!r}"
            )
        _check_positive_finite("integration_step", self.integration_step, self.wheel_time_constant / 2,
                               "at most wheel_time_constant / 2 so that RK4 resolves the wheel servo")
        if self.max_torque * self.integration_step > 0.05 * self.max_wheel_momentum:
            # A wheel may overshoot h_max by up to one step of full torque; keep that small
            # so the observation bound on h (1.1 h_max) always holds.
            raise ValueError(
                f"max_torque * integration_step must be <= 0.05 * max_wheel_momentum = "
                f"{0.05 * self.max_wheel_momentum:g} N m s, got {self.max_torque * self.integration_step:g}"
            )
        j1, j2, j3 = inertia
        jw = float(self.wheel_inertia)
        row = np.empty(N_PARAMS)
        row[PARAMS["inertia"]] = inertia
        row[PARAMS["wheel_inertia"]] = jw
        row[PARAMS["max_torque"]] = self.max_torque
        row[PARAMS["max_wheel_momentum"]] = self.max_wheel_momentum
        row[PARAMS["wheel_time_constant"]] = self.wheel_time_constant
        row[PARAMS["residual_momentum"]] = self.residual_momentum
        row[PARAMS["integration_step"]] = self.integration_step
        row[PARAMS["inv_coupled_inertia"]] = (1.0 / (j1 - jw), 1.0 / (j2 - jw), 1.0 / j3)
        row[PARAMS["inv_inertia12"]] = (1.0 / j1, 1.0 / j2)
        row[PARAMS["inv_wheel_time_constant"]] = 1.0 / self.wheel_time_constant
        row[PARAMS["inv_max_torque"]] = 1.0 / self.max_torque
        row.setflags(write=False)
        object.__setattr__(self, "_row", row)

    @classmethod
    def coerce(cls, params: Any) -> SpacecraftParams:
        """``params`` itself, the defaults for None, or the defaults with a mapping's overrides (names checked,
        e.g. ``{"max_wheel_momentum": 1.0}``: what ``--env-kwargs params:...`` and the cards carry)."""
        if params is None:
            return cls()
        if isinstance(params, cls):
            return params
        if isinstance(params, Mapping):
            from ssap_env.keywords import check_keywords

            names = [f.name for f in fields(cls) if f.init]
            check_keywords("params", params, names)
            return cls(**params)
        raise TypeError(f"params must be a SpacecraftParams or a mapping of its fields, got {type(params).__name__}")

    @property
    def wheel_axes(self) -> NDArray[np.float64]:
        """Wheel spin axes in body components as columns, S = [e1 e2] (3x2)."""
        return np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])

    @property
    def inertia_matrix(self) -> NDArray[np.float64]:
        """Principal inertia J as a 3x3 diagonal matrix, kg m^2."""
        return np.diag(self.inertia)

    def as_row(self) -> NDArray[np.float64]:
        """Packed read-only float64 row (:data:`ssap_env.layout.PARAMS`) for the compiled kernels."""
        return self._row

    def as_dict(self) -> dict[str, Any]:
        """The fields as JSON-ready values (``coerce`` of it gives these parameters back)."""
        return {f.name: (list(getattr(self, f.name)) if f.name == "inertia" else getattr(self, f.name))
                for f in fields(self) if f.init}

    def replace(self, **changes: Any) -> SpacecraftParams:
        """A copy with some fields changed (validated again)."""
        values = self.as_dict()
        unknown = set(changes) - set(values)
        if unknown:
            raise TypeError(f"unknown SpacecraftParams field(s) {sorted(unknown)}; allowed: {sorted(values)}")
        values.update(changes)
        return SpacecraftParams(**values)
