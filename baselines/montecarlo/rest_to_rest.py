"""Rest-to-rest maneuvers (paper Section 4.1, Figs. 4-6) under both readings of the text.

The paper builds the initial rest state from the Eq. 13 angles of the initial pointing
direction (elevation alpha0) and adds the azimuth beta0 to one angle. As printed
(``reading="precession"``): Psi0 = Psi* + beta0, Theta0 = pi/2, Phi0 = Phi* -- a
rotation of the whole spacecraft about H, so sigma points at azimuth beta0. docs/errata.md
item 9 finds that cases A and B then need the same spin change; with
``reading="spin"`` (Psi0 = Psi*, Phi0 = Phi* + beta0) case B starts next to Phi_f, as
the paper describes. Both are computed and reported.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ssap_env.attitude import dcm_from_euler313, quat_from_dcm
from ssap_env.geometry import rest_angles
from ssap_env.scenario import PAPER_SENSOR_ELEVATION

__all__ = ["READINGS", "rest_state", "rest_states_grid", "CASE_A", "CASE_B"]

FloatArray = NDArray[np.float64]
READINGS = ("precession", "spin")
CASE_A = (-64.0, -105.0)  # (alpha0, beta0) in deg, paper: t_f = 438 s
CASE_B = (-64.0, 105.0)  # paper: t_f = 67 s


def rest_state(alpha0: FloatArray, beta0: FloatArray, reading: str, residual_momentum: float,
               sensor_elevation: float = PAPER_SENSOR_ELEVATION) -> FloatArray:
    """(N, 9) rest states for initial elevations/azimuths (rad); H along N3, F_I = N."""
    if reading not in READINGS:
        raise ValueError(f"reading must be one of {READINGS}, got {reading!r}")
    a = np.atleast_1d(np.asarray(alpha0, dtype=np.float64))
    b = np.atleast_1d(np.asarray(beta0, dtype=np.float64))
    lam = sensor_elevation
    if np.any(np.abs(a) > math.pi / 2 - abs(lam)):
        raise ValueError(f"alpha0 must satisfy |alpha0| <= 90 - lambda = {90 - math.degrees(lam):g} deg")
    psi, phi = rest_angles(np.full_like(a, lam), a)
    if reading == "precession":
        psi = psi + b
    else:
        phi = phi + b
    angles = np.stack([psi, np.full_like(psi, math.pi / 2), phi], axis=-1)
    t_bi = dcm_from_euler313(angles)
    q = quat_from_dcm(np.swapaxes(t_bi, -1, -2))  # C_NB = T_BI^T since F_I = N
    h = residual_momentum * np.stack([np.sin(phi), np.cos(phi)], axis=-1)
    return np.concatenate([q, np.zeros((len(a), 3)), h], axis=-1)


def rest_states_grid(alpha_deg: FloatArray, beta_deg: FloatArray, reading: str,
                     residual_momentum: float) -> FloatArray:
    """Rest states on the (alpha0, beta0) grid, shape (len(alpha) * len(beta), 9), alpha-major."""
    aa, bb = np.meshgrid(np.radians(alpha_deg), np.radians(beta_deg), indexing="ij")
    return rest_state(aa.ravel(), bb.ravel(), reading, residual_momentum)
