"""The paper's nested singular-perturbation law (Sections 3.2-3.4), compiled.

One scalar kernel, :func:`wheel_momentum_command`, maps the attitude relative to the
target frame F_I (as the matrix T_BI), the wheel momenta and the plant constants to
the wheel-momentum command h_bar_des of Eq. 28. Everything that uses the controller
calls it: the continuous-time closed loop of :mod:`baselines.montecarlo.closed_loop` (inside
every RK4 stage) and the observation-driven policy of :mod:`baselines.policies.analytic`.

Law, step by step (paper equation numbers; errata in ``docs/errata.md``,
each checked against Table 1 by ``python -m baselines.montecarlo.paper``):

1. 3-1-3 angles (Psi, Theta, Phi) of B relative to F_I from T_BI (Section 2.2).
2. Precession: Psi_dot_des = e_Psi / tau_Psi, e_Psi = wrap(Psi_f - Psi) (Eq. 20),
   bounded one-sidedly by k H0 / J3 (Section 3.3) so the denominator below never
   vanishes.
3. Spin (outer loop, Eq. 27 with the sign of Eq. 19, docs/errata.md item 1):
   Phi_dot_des = e_Phi / tau_Phi; sin eps = -Phi_dot_des / (H0/J3 - Psi_dot_des)
   (docs/errata.md item 2), |eps| <= eps_max; Theta* = pi/2 + eps and
   Theta_dot_des = (Theta* - Theta) / tau_Theta.
4. Inner loop, Eq. 21: h_des = H0 (sPhi sTheta, cPhi sTheta) + (-J1 (Theta_dot cPhi +
   Psi_dot sPhi sTheta), J2 (Theta_dot sPhi - Psi_dot cPhi sTheta)).
5. Saturation management (Eqs. 28-29): u_i = (h_des,i - h_i) / tau_h, f = max|u| / g_max;
   if f > 1 the rate terms are scaled by k_sat = K [1 - kappa (1 - exp(-(f-1)^2))],
   K from the most saturated wheel (Section 3.4), clipped to [0, 1] and set to 0 where
   its denominator vanishes (docs/errata.md item 5).
6. The wheel servo (Eq. 22, docs/errata.md item 4) then turns h_bar_des into motor torque:
   that is :func:`ssap_env.dynamics.momentum_law`, followed by the actuator clipping.

Euler singularity (Theta = 0 or pi, end of Section 3.2): Psi and Phi are then not
separately defined; the law uses Psi = 0 and the combined angle for Phi, which keeps
Eq. 18 exact, so Theta_dot_des > 0 moves the spacecraft off the singularity (this
is the "initial control action" the paper asks for).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines.montecarlo import vector_math
from ssap_env.attitude import euler313_entries
from ssap_env.jit import kernel

__all__ = ["ControllerParams", "wheel_momentum_command", "wheel_momentum_command_simd", "CTRL_SIZE"]

FloatArray = NDArray[np.float64]
TARGET_SOLUTIONS = ("first", "second", "nearest")

# controller row layout
_RATE_PSI, _RATE_THETA, _RATE_PHI, _SIN_EPS, _K_PSI, _KAPPA, _WRAP = range(7)  # rates = 1 / tau
CTRL_SIZE = 7


@dataclass(frozen=True)
class ControllerParams:
    """Tunables of the analytic controller; defaults reproduce the paper's Table 1.

    Attributes:
        tau_psi: precession time constant tau_Psi, s (paper: 2 s).
        tau_theta: nutation time constant tau_Theta, s (paper: 2 s).
        tau_phi: spin time constant tau_Phi, s (paper: 20 s).
        eps_max_deg: bound on the nutation increment eps_Theta, deg (not given in the
            paper; 15 deg reproduces Table 1, docs/errata.md item 7).
        k_psi: the k < 1 of the bound Psi_dot_des <= k H0 / J3 (not given; 0.85).
        kappa: attenuation factor of Eq. 29, 0 < kappa < 1 (paper: 0.1).
        target_solution: which Eq. 13 rest attitude is the target: ``"first"``
            (default, reproduces Table 1), ``"second"``, or ``"nearest"`` to the
            attitude at the start of the episode.
        wrap_errors: wrap e_Psi and e_Phi to [-pi, pi] (default True).
    """

    tau_psi: float = 2.0
    tau_theta: float = 2.0
    tau_phi: float = 20.0
    eps_max_deg: float = 15.0
    k_psi: float = 0.85
    kappa: float = 0.1
    target_solution: str = "first"
    wrap_errors: bool = True

    def __post_init__(self) -> None:
        for name in ("tau_psi", "tau_theta", "tau_phi"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive time in s, got {v!r}")
        if not (0 < self.eps_max_deg < 90):
            raise ValueError(f"eps_max_deg must be in (0, 90) deg, got {self.eps_max_deg!r}")
        if not (0 < self.k_psi < 1):
            raise ValueError(f"k_psi must be in (0, 1), got {self.k_psi!r}")
        if not (0 < self.kappa < 1):
            raise ValueError(f"kappa must be in (0, 1), got {self.kappa!r}")
        if self.target_solution not in TARGET_SOLUTIONS:
            raise ValueError(f"target_solution must be one of {TARGET_SOLUTIONS}, got {self.target_solution!r}")

    def as_row(self) -> FloatArray:
        """Packed float64 row for the compiled law (time constants as their reciprocals)."""
        return np.array([1.0 / self.tau_psi, 1.0 / self.tau_theta, 1.0 / self.tau_phi,
                         math.sin(math.radians(self.eps_max_deg)),
                         self.k_psi, self.kappa, 1.0 if self.wrap_errors else 0.0])


@kernel(inline=True)
def _wrap(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    # np.floor, not math.floor: the same value, but a float (math.floor returns an int,
    # whose conversions keep a loop over SIMD lanes from vectorizing)
    return float(a - 2.0 * math.pi * np.floor((a + math.pi) / (2.0 * math.pi)))


@kernel(inline=True, contract=True)
def euler313_entries_simd(t11: float, t12: float, t13: float, t23: float, t31: float, t32: float, t33: float
                          ) -> tuple[float, float, float, float, float, float]:
    """:func:`ssap_env.attitude.euler313_entries` with :mod:`baselines.montecarlo.vector_math`, branch-free.

    The singular case picks its atan2 arguments (y, x) by selects, and sin Phi, cos Phi
    as their ratios to their norm (exact for Phi = atan2(y, x)) instead of calling sin and
    cos, so a loop over SIMD lanes has no branch. A few ulp from the libm version; opt-in.
    """
    sth = math.sqrt(t13 * t13 + t23 * t23)
    theta = vector_math.atan2(sth, t33)
    singular = sth < 1e-12
    y = (t12 if t33 > 0 else -t12) if singular else t13
    x = t11 if singular else t23
    psi = 0.0 if singular else vector_math.atan2(t31, -t32)
    phi = vector_math.atan2(y, x)
    inv = 1.0 / math.sqrt(y * y + x * x)
    return psi, theta, phi, sth, y * inv, x * inv


def _make_law(euler313_fn: Any, asin_fn: Any, exp_fn: Any, contract: bool = False) -> Any:
    """The law of the module docstring over the given Euler-angle, asin and exp functions.

    Written once and compiled twice: with libm (:func:`wheel_momentum_command`, the
    default everywhere) and with the vectorizable functions of :mod:`baselines.montecarlo.vector_math`
    (:func:`wheel_momentum_command_simd`, the opt-in SIMD closed loop, with FMA contraction).
    """

    @kernel(inline=True, contract=contract, cache=False)
    def law(t11: float, t12: float, t13: float, t23: float, t31: float, t32: float, t33: float,
            h1: float, h2: float, j1: float, j2: float, j3: float, h0: float, g_max: float,
            tau_h: float, psi_f: float, phi_f: float, c: FloatArray) -> tuple[float, float]:
        """h_bar_des (N m s) of Eq. 28 for one state (arguments: see wheel_momentum_command)."""
        psi, theta, phi, sth, sph, cph = euler313_fn(t11, t12, t13, t23, t31, t32, t33)
        e_psi = psi_f - psi
        e_phi = phi_f - phi
        if c[_WRAP] > 0.0:
            e_psi = _wrap(e_psi)
            e_phi = _wrap(e_phi)
        spin = h0 / j3
        psi_dot = min(e_psi * c[_RATE_PSI], c[_K_PSI] * spin)
        s_eps = -(e_phi * c[_RATE_PHI]) / (spin - psi_dot)
        s_eps = min(c[_SIN_EPS], max(-c[_SIN_EPS], s_eps))
        theta_dot = (0.5 * math.pi + asin_fn(s_eps) - theta) * c[_RATE_THETA]
        b1 = h0 * sph * sth
        b2 = h0 * cph * sth
        r1 = -j1 * (theta_dot * cph + psi_dot * sph * sth)
        r2 = j2 * (theta_dot * sph - psi_dot * cph * sth)
        h1d = b1 + r1
        h2d = b2 + r2
        # f = max|u_i| / g_max with u_i = (h_des,i - h_i) / tau_h
        f = max(abs(h1d - h1), abs(h2d - h2)) / (tau_h * g_max)
        u1 = h1d - h1
        u2 = h2d - h2
        if f > 1.0:
            # K from the most saturated wheel: its command moves by tau_h g_max this instant
            if abs(u1) >= abs(u2):
                hs = h1 + tau_h * g_max * (1.0 if h1d > h1 else -1.0)
                num, den = hs - b1, r1
            else:
                hs = h2 + tau_h * g_max * (1.0 if h2d > h2 else -1.0)
                num, den = hs - b2, r2
            k = num / den if abs(den) > 1e-300 else 0.0
            k = min(1.0, max(0.0, k))
            k_sat = k * (1.0 - c[_KAPPA] * (1.0 - exp_fn(-(f - 1.0) * (f - 1.0))))
            h1d = b1 + k_sat * r1
            h2d = b2 + k_sat * r2
        return h1d, h2d

    return law


#: h_bar_des (N m s) of Eq. 28 for one state, with libm: t_ij are entries of T_BI (B
#: relative to F_I), h the wheel momenta (N m s), j the principal inertia (kg m^2),
#: h0 = |H| (N m s), g_max (N m), tau_h (s), (psi_f, phi_f) the target rest angles (rad)
#: and ``c`` the ``ControllerParams.as_row()``.
wheel_momentum_command = _make_law(euler313_entries, math.asin, math.exp)
#: the same law with :mod:`baselines.montecarlo.vector_math` (a few ulp from libm; opt-in only)
wheel_momentum_command_simd = _make_law(euler313_entries_simd, vector_math.asin, vector_math.exp, contract=True)
