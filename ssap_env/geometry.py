"""The paper's pointing geometry (Sections 2.2-2.4): frame, feasibility, rest attitudes.

Symbols: sigma is the body-fixed sensor axis (body components), tau the inertially fixed
target direction and H the total angular momentum (both inertial components, frame N).

* lambda = elevation of sigma over the wheel plane e1-e2, eta its azimuth from e1
  (sigma_B = (cos l cos eta, cos l sin eta, sin l)).
* F_I (Eq. 5): o3 = H/|H|, o2 = H x tau / |H x tau|, o1 = o2 x o3, so tau lies in
  the o1-o3 plane: tau_I = (cos alpha, 0, sin alpha), alpha = elevation of tau over the
  plane normal to H. If tau is parallel to H, o1 is the unit vector normal to H
  closest to N's x axis (or y axis if H is along x).
* Feasibility (Eq. 11): |alpha| <= pi/2 - |lambda|.
* Rest attitudes (Eq. 13), 3-1-3 angles of B relative to F_I:
  (Psi*, pi/2, Phi* - eta) and (pi - Psi*, pi/2, pi - Phi* - eta), with
  Psi* = asin(sin lambda / cos alpha) and Phi* = atan2(sin alpha, cos alpha cos Psi*);
  at rest the wheels hold h = H0 (sin Phi, cos Phi) (Eq. 14), Phi the body spin angle.

The paper restricts lambda to [0, pi/2] by its choice of body frame; every formula here
holds for signed lambda, so sigma may point anywhere.
All functions are batched over a leading axis (a single vector also works).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ssap_env.attitude import dcm_from_euler313, quat_from_dcm

__all__ = [
    "FEASIBILITY_TOL",
    "perpendicular",
    "Geometry",
    "sensor_angles",
    "sensor_axis",
    "reference_axis",
    "target_frame",
    "target_elevation",
    "feasibility_margin",
    "check_feasible",
    "rest_angles",
    "rest_euler_angles",
    "rest_attitudes",
    "sample_admissible_targets",
]

FloatArray = NDArray[np.float64]


#: rad: rounding slack of the Eq. 11 check (the angles carry errors of a few ulps of pi/2)
FEASIBILITY_TOL = 1e-14


# The reset of every episode goes through these helpers row by row: they do numpy's arithmetic
# (np.linalg.norm along an axis, np.cross) on the same arrays, bit for bit, without its
# per-call Python overhead (axis normalization, moveaxis), which was half of a reset's time.
def _norm(a: FloatArray) -> FloatArray:
    """``np.linalg.norm(a, axis=-1, keepdims=True)``: the same reduction, bit for bit."""
    n: FloatArray = np.sqrt(np.add.reduce(a * a, axis=-1, keepdims=True))
    return n


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """``np.cross(a, b)`` of (..., 3) arrays: the same products and differences, bit for bit."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _unit(v: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(v, dtype=np.float64)
    if a.shape[-1:] != (3,):
        raise ValueError(f"Expected `{name}` to have shape (..., 3), got {a.shape}.")
    n = _norm(a)
    if not np.isfinite(a).all() or (n < 1e-12).any():
        raise ValueError(f"`{name}` must be a finite vector of nonzero length, got {a.tolist()}")
    unit: FloatArray = a / n
    return unit


def check_row_count(n: int, name: str = "n") -> None:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"{name} must be a non-negative integer (number of rows), got {n!r}")


def sensor_axis(elevation: float, azimuth: float = 0.0) -> FloatArray:
    """sigma_B from its elevation lambda over the wheel plane and azimuth eta (rad)."""
    if not (math.isfinite(elevation) and abs(elevation) <= math.pi / 2 and math.isfinite(azimuth)):
        raise ValueError(f"sensor elevation must be in [-pi/2, pi/2] rad and azimuth finite, "
                         f"got elevation={elevation!r}, azimuth={azimuth!r}")
    return np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                     np.sin(elevation)])


def sensor_angles(sigma_b: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(lambda, eta) in rad of body axes sigma_B: elevation over e1-e2, azimuth from e1."""
    s = _unit(sigma_b, "sigma_b")
    lam = np.arctan2(s[..., 2], np.hypot(s[..., 0], s[..., 1]))
    eta = np.arctan2(s[..., 1], s[..., 0])
    return lam, eta


def reference_axis(h_n: ArrayLike) -> FloatArray:
    """A coordinate axis not parallel to H, to fix a frame about H when nothing else does (batched).

    N's x axis, or its y axis where H is within 26 deg of x (|H_x| >= 0.9 |H|).
    """
    u = _unit(h_n, "h_n")
    axis: FloatArray = np.where(np.abs(u[..., :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    return axis


def target_frame(h_n: ArrayLike, tau_n: ArrayLike) -> FloatArray:
    """C_IN (rows o1, o2, o3 in N components) of the Eq. 5 frame; shape (..., 3, 3)."""
    o3 = _unit(h_n, "h_n")
    tau = _unit(tau_n, "tau_n")
    o3, tau = np.broadcast_arrays(o3, tau)
    o2 = _cross(o3, tau)
    n2 = _norm(o2)
    parallel = n2[..., 0] < 1e-12
    if np.any(parallel):
        # tau parallel to H: any o1 normal to H will do (paper, after Eq. 5); take the
        # one closest to N's x axis so that the choice is deterministic.
        ref = reference_axis(o3)
        o1p = ref - np.sum(ref * o3, axis=-1, keepdims=True) * o3
        o1p /= _norm(o1p)
        o2p = _cross(o3, o1p)
        o2 = np.where(parallel[..., None], o2p, o2 / np.where(parallel[..., None], 1.0, n2))
    else:
        o2 = o2 / n2
    o1 = _cross(o2, o3)
    return np.stack([o1, o2, o3], axis=-2)


def target_elevation(h_n: ArrayLike, tau_n: ArrayLike) -> FloatArray:
    """alpha in [-pi/2, pi/2] rad: elevation of tau over the plane normal to H."""
    hh = _unit(h_n, "h_n")
    tau = _unit(tau_n, "tau_n")
    s = np.sum(hh * tau, axis=-1)
    c = _norm(_cross(hh, tau))[..., 0]
    elevation: FloatArray = np.arctan2(s, c)
    return elevation


def feasibility_margin(sigma_b: ArrayLike, h_n: ArrayLike, tau_n: ArrayLike) -> FloatArray:
    """pi/2 - |lambda| - |alpha| in rad (Eq. 11): >= 0 where the pointing is feasible."""
    lam, _ = sensor_angles(sigma_b)
    return np.pi / 2 - np.abs(lam) - np.abs(target_elevation(h_n, tau_n))


def check_feasible(sigma_b: ArrayLike, h_n: ArrayLike, tau_n: ArrayLike, name: str = "target") -> None:
    """Raise ``ValueError`` naming the bound if the pointing is infeasible (Eq. 11).

    A margin down to ``-FEASIBILITY_TOL`` counts as on the boundary: a target built
    exactly on it comes out a few ulps outside about 10 % of the time.
    """
    lam, _ = sensor_angles(sigma_b)
    alpha = target_elevation(h_n, tau_n)
    _check_margin(lam, alpha, name)


def _check_margin(lam: FloatArray, alpha: FloatArray, name: str) -> FloatArray:
    """The Eq. 11 margin pi/2 - |lambda| - |alpha| of the given angles; raises as :func:`check_feasible`."""
    margin: FloatArray = np.pi / 2 - np.abs(lam) - np.abs(alpha)
    m = np.atleast_1d(margin)
    if (m < -FEASIBILITY_TOL).any():
        i = int(np.argmin(m))
        lam_i = float(np.atleast_1d(lam)[min(i, np.size(lam) - 1)])
        alpha_i = float(np.atleast_1d(alpha)[i])
        raise ValueError(
            f"{name} is not admissible: its elevation over the plane normal to H is |alpha| = "
            f"{np.degrees(abs(alpha_i)):.6g} deg, but Eq. 11 allows |alpha| <= 90 - |lambda| = "
            f"{90 - np.degrees(abs(lam_i)):.6g} deg for this sensor axis (lambda = {np.degrees(lam_i):.6g} deg)"
        )
    return margin


@dataclass(frozen=True)
class Geometry:
    """Rest attitudes of one or more pointing problems (batch axis first).

    Attributes:
        c_in: (N, 3, 3) frame F_I as rows in N components (v_I = c_in v_N).
        alpha, lam, eta: (N,) target elevation, sensor elevation and azimuth, rad.
        euler: (N, 2, 3) (Psi, Theta, Phi) of the two Eq. 13 solutions, B relative to F_I.
        quat: (N, 2, 4) the same attitudes as quaternions of B relative to N.
        wheel_momentum: (N, 2, 2) wheel momenta h (N m s) that hold each rest attitude.
        margin: (N,) feasibility margin pi/2 - |lambda| - |alpha|, rad.
    """

    c_in: FloatArray
    alpha: FloatArray
    lam: FloatArray
    eta: FloatArray
    euler: FloatArray
    quat: FloatArray
    wheel_momentum: FloatArray
    margin: FloatArray


def rest_angles(lam: ArrayLike, alpha: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(Psi*, Phi*) of Eq. 13 in rad for sensor elevation lambda and target elevation alpha (feasible).

    sin Psi* = sin(lambda) / cos(alpha). Near the boundary arcsin of that ratio loses
    half the digits (a fold), so cos(alpha) cos(Psi*) = sqrt(cos^2 alpha - sin^2 lambda)
    is taken from the margin m: cos|alpha| - sin|lambda| = 2 sin((pi/2 - |lambda| + |alpha|)/2) sin(m/2).
    tau parallel to H (cos alpha = 0) is admissible only with lambda = 0, where any Psi
    works: atan2(0, 0) takes Psi* = 0.
    """
    lam = np.asarray(lam, dtype=np.float64)
    alpha = np.asarray(alpha, dtype=np.float64)
    cos_a = np.cos(alpha)
    margin = np.pi / 2 - np.abs(lam) - np.abs(alpha)
    gap = 2.0 * np.sin((np.pi / 2 - np.abs(lam) + np.abs(alpha)) / 2) * np.sin(np.maximum(margin, 0.0) / 2)
    cos_a_cos_psi = np.sqrt(gap * (cos_a + np.abs(np.sin(lam))))
    psi: FloatArray = np.arctan2(np.sin(lam), cos_a_cos_psi)
    phi: FloatArray = np.arctan2(np.sin(alpha), cos_a_cos_psi)
    return psi, phi


def rest_euler_angles(lam: ArrayLike, eta: ArrayLike, alpha: ArrayLike) -> FloatArray:
    """(N, 2, 3) 3-1-3 angles (Psi, Theta, Phi) of B relative to F_I of both Eq. 13 solutions, wrapped to [-pi, pi]."""
    psi, phi = rest_angles(lam, alpha)
    eta = np.asarray(eta, dtype=np.float64)
    half_pi = np.full_like(psi, np.pi / 2)
    e1 = np.stack([psi, half_pi, phi - eta], axis=-1)
    e2 = np.stack([np.pi - psi, half_pi, np.pi - phi - eta], axis=-1)
    euler = np.stack([e1, e2], axis=-2)
    wrapped: FloatArray = np.concatenate([np.angle(np.exp(1j * euler[..., :1])), euler[..., 1:2],
                                          np.angle(np.exp(1j * euler[..., 2:]))], axis=-1)
    return wrapped


def rest_attitudes(sigma_b: ArrayLike, h_n: ArrayLike, tau_n: ArrayLike) -> Geometry:
    """The two rest attitudes of Eq. 13 and the wheel momenta that hold them.

    Raises ``ValueError`` if the target is not admissible (Eq. 11). Shapes: sigma_b,
    h_n and tau_n are (3,) or (N, 3); the result is batched with N >= 1.
    """
    sigma = np.atleast_2d(_unit(sigma_b, "sigma_b"))
    h = np.atleast_2d(np.asarray(h_n, dtype=np.float64))
    tau = np.atleast_2d(_unit(tau_n, "tau_n"))
    sigma, h, tau = np.broadcast_arrays(sigma, h, tau)
    lam, eta = sensor_angles(sigma)
    alpha = target_elevation(h, tau)
    margin = _check_margin(lam, alpha, "target")
    h0 = _norm(h)[..., 0]
    c_in = target_frame(h, tau)
    euler = rest_euler_angles(lam, eta, alpha)
    t_bi = dcm_from_euler313(euler)  # (N, 2, 3, 3)
    c_nb = np.einsum("nji,nklj->nkil", c_in, t_bi)  # C_NB = C_IN^T T_BI^T
    quat = quat_from_dcm(c_nb)
    spin = euler[..., 2]
    wheel = h0[:, None, None] * np.stack([np.sin(spin), np.cos(spin)], axis=-1)
    return Geometry(c_in=c_in, alpha=alpha, lam=lam, eta=eta, euler=euler, quat=quat,
                    wheel_momentum=wheel, margin=margin)


def sample_admissible_targets(rng: np.random.Generator, sigma_b: ArrayLike, h_n: ArrayLike,
                              n: int) -> FloatArray:
    """n target directions tau_N uniform over the admissible part of the unit sphere.

    Uniform on the sphere means sin(alpha) uniform in [-sin a_max, sin a_max] with
    a_max = pi/2 - |lambda| and the azimuth about H uniform; two draws per target
    (sin alpha first, azimuth second).
    """
    check_row_count(n)
    lam, _ = sensor_angles(sigma_b)
    a_max = np.pi / 2 - np.abs(float(np.asarray(lam).reshape(-1)[0]))
    frame = target_frame(h_n, perpendicular(h_n))
    draws = rng.random((n, 2))
    s = (2.0 * draws[:, 0] - 1.0) * np.sin(a_max)
    beta = 2.0 * np.pi * draws[:, 1]
    c = np.sqrt(np.clip(1.0 - s * s, 0.0, None))
    tau_i = np.stack([c * np.cos(beta), c * np.sin(beta), s], axis=-1)
    tau_n: FloatArray = tau_i @ frame  # I -> N components: v_N = C_IN^T v_I
    return tau_n


def perpendicular(v: ArrayLike) -> FloatArray:
    """A unit vector normal to v (3,), from :func:`reference_axis`: to fix a frame about H, or about a target."""
    u = _unit(v, "h_n")
    ref = reference_axis(u.reshape(-1, 3)[0])
    p: FloatArray = ref - np.dot(u, ref) * u
    return p / np.linalg.norm(p)
