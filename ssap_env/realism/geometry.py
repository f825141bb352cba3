"""The pointing geometry recomputed from the current H, compiled (the realistic path under external torque).

The same formulas as :func:`ssap_env.geometry.rest_attitudes` (Eqs. 5, 11, 13), row by row
and in place on the task rows, because the realistic path needs them after every step
(numpy's version costs ~1 ms per call, which was 77 % of a single-env step).
``tests/test_realism_env.py`` checks the two against each other.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ssap_env.attitude import dcm_entries, quat_from_dcm_row
from ssap_env.geometry import FEASIBILITY_TOL
from ssap_env.jit import kernel
from ssap_env.layout import K_CIN, K_POBS, K_REST, K_TAU, P_HMAX, P_J, X_H, X_Q, X_W

__all__ = ["follow_momentum"]

FloatArray = NDArray[np.float64]


@kernel
def follow_momentum(x: FloatArray, p: FloatArray, lam: float, eta: float, tau: FloatArray, update_h: bool,
                    task: FloatArray, h_n: FloatArray, admissible: NDArray[np.bool_]) -> None:
    """H_N of every state row into ``h_n``; where the target ``tau`` (N, 3) stays admissible for it,
    the task row's target frame, rest attitudes, target and (``update_h``) |H| entry from that H.

    ``lam``, ``eta``: the sensor axis's elevation and azimuth (rad). Rows whose target is no longer
    admissible keep their task row and get ``admissible`` False.
    """
    c = np.empty((3, 3))
    for i in range(x.shape[0]):
        xi = x[i]
        pi_ = p[i]
        n00, n01, n02, n10, n11, n12, n20, n21, n22 = dcm_entries(xi[X_Q], xi[X_Q + 1], xi[X_Q + 2], xi[X_Q + 3])
        b0 = pi_[P_J] * xi[X_W] + xi[X_H]
        b1 = pi_[P_J + 1] * xi[X_W + 1] + xi[X_H + 1]
        b2 = pi_[P_J + 2] * xi[X_W + 2]
        h0 = n00 * b0 + n01 * b1 + n02 * b2
        h1 = n10 * b0 + n11 * b1 + n12 * b2
        h2 = n20 * b0 + n21 * b1 + n22 * b2
        h_n[i, 0], h_n[i, 1], h_n[i, 2] = h0, h1, h2
        hn = math.sqrt(h0 * h0 + h1 * h1 + h2 * h2)
        o30, o31, o32 = h0 / hn, h1 / hn, h2 / hn
        t0, t1, t2 = tau[i, 0], tau[i, 1], tau[i, 2]
        o20, o21, o22 = o31 * t2 - o32 * t1, o32 * t0 - o30 * t2, o30 * t1 - o31 * t0
        s = math.sqrt(o20 * o20 + o21 * o21 + o22 * o22)
        alpha = math.atan2(o30 * t0 + o31 * t1 + o32 * t2, s)
        margin = math.pi / 2 - abs(lam) - abs(alpha)
        admissible[i] = margin >= -FEASIBILITY_TOL
        if not admissible[i] or s < 1e-12:
            continue  # lost target, or tau along H (only with lambda = 0): keep the last geometry
        o20, o21, o22 = o20 / s, o21 / s, o22 / s
        o10, o11, o12 = o21 * o32 - o22 * o31, o22 * o30 - o20 * o32, o20 * o31 - o21 * o30
        cin = (o10, o11, o12, o20, o21, o22, o30, o31, o32)
        for k in range(9):
            task[i, K_CIN + k] = cin[k]
        # Eq. 13 angles, as geometry.rest_angles (the margin form keeps the digits near the boundary)
        cos_a = math.cos(alpha)
        gap = 2.0 * math.sin((math.pi / 2 - abs(lam) + abs(alpha)) / 2) * math.sin(max(margin, 0.0) / 2)
        cacp = math.sqrt(gap * (cos_a + abs(math.sin(lam))))
        psi = math.atan2(math.sin(lam), cacp)
        phi = math.atan2(math.sin(alpha), cacp)
        for sol in range(2):
            ps = psi if sol == 0 else math.pi - psi
            ph = phi - eta if sol == 0 else math.pi - phi - eta
            sps, cps, sph, cph = math.sin(ps), math.cos(ps), math.sin(ph), math.cos(ph)
            # T_BI = R3(Phi) R1(pi/2) R3(Psi) (geometry.dcm_from_euler313 with sin Theta = 1, cos Theta = 0)
            tb = (cph * cps, cph * sps, sph, -sph * cps, -sph * sps, cph, sps, -cps, 0.0)
            for a in range(3):
                for b in range(3):
                    # C_NB = C_IN^T T_BI^T: C_NB[a, b] = sum_j C_IN[j, a] T_BI[b, j]
                    c[a, b] = cin[a] * tb[3 * b] + cin[3 + a] * tb[3 * b + 1] + cin[6 + a] * tb[3 * b + 2]
            quat_from_dcm_row(c, task[i, K_REST + 4 * sol:K_REST + 4 * sol + 4])
        task[i, K_TAU] = math.cos(alpha)
        task[i, K_TAU + 1] = 0.0
        task[i, K_TAU + 2] = math.sin(alpha)
        if update_h:
            task[i, K_POBS + 3] = hn / pi_[P_HMAX]
