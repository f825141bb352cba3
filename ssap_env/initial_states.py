"""Initial states: the paper's Monte Carlo distribution, rest-to-rest and near-target starts, explicit states.

All samplers are batched (``n`` rows of the 9-element state of :mod:`ssap_env.dynamics`)
and draw their random numbers row by row, so ``n`` draws at once equal ``n`` single
draws from the same generator: the single env, the vector env and the Monte Carlo
tools see the same starts for the same seed.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ssap_env.attitude import dcm_from_quat
from ssap_env.dynamics import STATE_SIZE
from ssap_env.geometry import (
    check_row_count,
    feasibility_margin,
    perpendicular,
    rest_attitudes,
    sample_admissible_targets,
)

__all__ = ["shoemake_quaternions", "paper_states", "rest_states", "near_target_states", "state_from_parts",
           "rates_for_momentum"]

FloatArray = NDArray[np.float64]
H_DIRECTION = np.array([0.0, 0.0, 1.0])  # default inertial direction of H (N's third axis)


def shoemake_quaternions(uvw: FloatArray) -> FloatArray:
    """Uniform random unit quaternions from uniform (u, v, w) in [0, 1)^3 (Shoemake 1992).

    The paper's Section 4.2 formula, reordered scalar first:
    q = (sqrt(u) cos 2 pi w, sqrt(1-u) sin 2 pi v, sqrt(1-u) cos 2 pi v, sqrt(u) sin 2 pi w).
    """
    u, v, w = uvw[:, 0], uvw[:, 1], uvw[:, 2]
    a, b = np.sqrt(1.0 - u), np.sqrt(u)
    return np.stack([b * np.cos(2 * np.pi * w), a * np.sin(2 * np.pi * v), a * np.cos(2 * np.pi * v),
                     b * np.sin(2 * np.pi * w)], axis=-1)


def rates_for_momentum(q: FloatArray, h: FloatArray, h_n: FloatArray, inertia: FloatArray) -> FloatArray:
    """Body rates w = J^-1 (C_BN H_N - S h) that give total momentum H_N (N m s)."""
    c_nb = dcm_from_quat(q)
    hb = np.einsum("...ji,...j->...i", c_nb, np.broadcast_to(h_n, q.shape[:-1] + (3,)))
    hb[..., 0:2] -= h
    w: FloatArray = hb / inertia
    return w


def paper_states(rng: np.random.Generator, n: int, inertia: ArrayLike, residual_momentum: ArrayLike) -> FloatArray:
    """Paper Section 4.2: uniform attitude, h_i0 = (2 s_i - 1) H0, w0 = J^-1 (T_BI (0,0,H0) - h).

    Five uniform draws per row: u, v, w (Shoemake), then s1, s2. ``inertia`` is (3,)
    or (n, 3), ``residual_momentum`` a scalar or (n,).
    """
    check_row_count(n)
    draws = rng.random((n, 5))
    q = shoemake_quaternions(draws[:, 0:3])
    h0 = np.broadcast_to(np.asarray(residual_momentum, dtype=np.float64), (n,))
    h = (2.0 * draws[:, 3:5] - 1.0) * h0[:, None]
    w = rates_for_momentum(q, h, h0[:, None] * H_DIRECTION, np.asarray(inertia, dtype=np.float64))
    return np.concatenate([q, w, h], axis=-1)


def rest_states(rng: np.random.Generator, n: int, sigma_b: ArrayLike, residual_momentum: ArrayLike) -> FloatArray:
    """Rest-to-rest starts: sigma at rest along a uniformly drawn admissible direction.

    Three draws per row: two for the direction (see ``sample_admissible_targets``),
    one to pick between the two rest attitudes of Eq. 13.
    """
    check_row_count(n)
    out = np.empty((n, STATE_SIZE))
    h0 = np.broadcast_to(np.asarray(residual_momentum, dtype=np.float64), (n,))
    for i in range(n):
        tau0 = sample_admissible_targets(rng, sigma_b, H_DIRECTION, 1)[0]
        k = int(rng.random() < 0.5)
        geo = rest_attitudes(sigma_b, h0[i] * H_DIRECTION, tau0)
        out[i, 0:4] = geo.quat[0, k]
        out[i, 4:7] = 0.0
        out[i, 7:9] = geo.wheel_momentum[0, k]
    return out


#: how many directions a near-target start may draw before giving up on an admissible one
NEAR_TARGET_TRIES = 64


def near_target_states(rng: np.random.Generator, n: int, sigma_b: ArrayLike, residual_momentum: ArrayLike,
                       target: ArrayLike, angle_range_rad: tuple[float, float]) -> FloatArray:
    """Captures: at rest (Eq. 13) with sigma a drawn angle away from ``target`` (H along N3).

    Three draws per try: the angle between sigma and the target, uniform in
    ``angle_range_rad``; its azimuth about the target, uniform; one of the two rest
    attitudes. A direction outside the admissible region (Eq. 11) is drawn again.
    ``target`` is (3,) or (n, 3), inertial.
    """
    check_row_count(n)
    lo, hi = angle_range_rad
    out = np.empty((n, STATE_SIZE))
    h0 = np.broadcast_to(np.asarray(residual_momentum, dtype=np.float64), (n,))
    taus = np.broadcast_to(np.asarray(target, dtype=np.float64), (n, 3))
    for i in range(n):
        tau = taus[i] / np.linalg.norm(taus[i])
        e1 = perpendicular(taus[i])
        e2 = np.cross(tau, e1)
        h_n = h0[i] * H_DIRECTION
        for _ in range(NEAR_TARGET_TRIES):
            u = rng.random(3)
            delta, phi = lo + (hi - lo) * u[0], 2.0 * np.pi * u[1]
            tau0 = np.cos(delta) * tau + np.sin(delta) * (np.cos(phi) * e1 + np.sin(phi) * e2)
            if float(np.asarray(feasibility_margin(sigma_b, h_n, tau0)).reshape(-1)[0]) >= 0.0:
                break
        else:
            raise ValueError(f"no admissible start within {np.degrees(lo):g}-{np.degrees(hi):g} deg of the target "
                             f"{tau.tolist()} in {NEAR_TARGET_TRIES} draws; the target is too close to the edge of "
                             f"the admissible region (Eq. 11) for this near_target_deg")
        k = int(u[2] < 0.5)
        geo = rest_attitudes(sigma_b, h_n, tau0)
        out[i, 0:4] = geo.quat[0, k]
        out[i, 4:7] = 0.0
        out[i, 7:9] = geo.wheel_momentum[0, k]
    return out


def state_from_parts(attitude: ArrayLike, rates: ArrayLike, wheel_momentum: ArrayLike) -> FloatArray:
    """Validated 9-element state from a quaternion (scalar first), rates (rad/s), h (N m s)."""
    parts = {"attitude": (attitude, 4), "rates": (rates, 3), "wheel_momentum": (wheel_momentum, 2)}
    arrays = []
    for name, (value, size) in parts.items():
        try:
            a = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"reset option {name!r} must be {size} real numbers, got {value!r}") from exc
        if a.shape != (size,):
            raise ValueError(f"reset option {name!r} must have shape ({size},), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"reset option {name!r} must be finite, got {a.tolist()}")
        arrays.append(a)
    q = arrays[0]
    nq = float(np.linalg.norm(q))
    if nq < 1e-12:
        raise ValueError(f"reset option 'attitude' must be a quaternion of nonzero norm, got {q.tolist()}")
    arrays[0] = q / nq
    return np.concatenate(arrays)
