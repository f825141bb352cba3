"""Attitude utilities: quaternions, rotation matrices, 3-1-3 Euler angles.

Conventions, used throughout the package:

* Quaternions are **scalar first**, ``q = (q0, q1, q2, q3)``, and give the attitude of
  the body frame B relative to an inertial frame N: ``v_N = q (x) v_B (x) q*``.
  ``dcm_from_quat(q)`` is therefore C_NB (body components -> inertial components);
  the paper's T_BI is its transpose. SciPy equivalent:
  ``Rotation.from_quat(q, scalar_first=True).as_matrix() == dcm_from_quat(q)``.
* Kinematics: ``dq/dt = 1/2 q (x) (0, w_B)`` with w_B the body rate in body components.
* 3-1-3 Euler angles (precession Psi, nutation Theta, spin Phi) of B relative to N:
  ``T_BN = R3(Phi) R1(Theta) R3(Psi)`` with passive elementary rotations, extracted as
  in the paper's Section 2.2: Psi = atan2(t31, -t32), Theta = acos(t33),
  Phi = atan2(t13, t23) (:func:`euler313_entries`). (SciPy: ``Rotation.from_euler('ZXZ', [Psi, Theta, Phi])``
  is C_NB.)

Every public function takes arrays with any leading batch shape, ``(..., 4)`` for
quaternions and ``(..., 3, 3)`` for matrices. The ``_``-prefixed scalar helpers are
the compiled building blocks that the kernels call; the public functions are thin
batched wrappers around them, so there is one implementation of each formula.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ssap_env.jit import kernel

__all__ = [
    "quat_multiply",
    "quat_conjugate",
    "quat_normalize",
    "dcm_from_quat",
    "quat_from_dcm",
    "rotate",
    "euler313_from_dcm",
    "dcm_from_euler313",
    "eigenaxis_angle",
    "quat_error_angle",
]

FloatArray = NDArray[np.float64]


# ----------------------------------------------------------------------------- compiled scalar helpers
@kernel(inline=True)
def qmul(a0: float, a1: float, a2: float, a3: float, b0: float, b1: float, b2: float, b3: float):  # type: ignore[no-untyped-def]
    """Hamilton product a (x) b, scalar first."""
    return (
        a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
        a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
        a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
        a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
    )


@kernel(inline=True)
def dcm_entries(q0: float, q1: float, q2: float, q3: float):  # type: ignore[no-untyped-def]
    """C_NB(q) (body -> inertial) entries, row-major, as a 9-tuple (allocation-free)."""
    return (
        q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2.0 * (q1 * q2 - q0 * q3), 2.0 * (q1 * q3 + q0 * q2),
        2.0 * (q1 * q2 + q0 * q3), q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3, 2.0 * (q2 * q3 - q0 * q1),
        2.0 * (q1 * q3 - q0 * q2), 2.0 * (q2 * q3 + q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3,
    )


@kernel(inline=True)
def dcm_product_entries(c: FloatArray, at: int, q0: float, q1: float, q2: float, q3: float):  # type: ignore[no-untyped-def]
    """Entries (row-major 9-tuple) of C C_NB(q), C the 3x3 matrix stored row-major in ``c[at:at + 9]``.

    With C = C_IN this is C_IB (body -> target frame), whose transpose is the paper's T_BI.
    """
    return frame_product_entries(c[at], c[at + 1], c[at + 2], c[at + 3], c[at + 4], c[at + 5], c[at + 6],
                                 c[at + 7], c[at + 8], q0, q1, q2, q3)


@kernel(inline=True)
def frame_product_entries(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float, d0: float, d1: float,
                          d2: float, q0: float, q1: float, q2: float, q3: float) -> tuple[float, ...]:
    """:func:`dcm_product_entries` with the rows (a, b, d) of C as scalars (for SIMD lanes)."""
    n00, n01, n02, n10, n11, n12, n20, n21, n22 = dcm_entries(q0, q1, q2, q3)
    return (
        a0 * n00 + a1 * n10 + a2 * n20, a0 * n01 + a1 * n11 + a2 * n21, a0 * n02 + a1 * n12 + a2 * n22,
        b0 * n00 + b1 * n10 + b2 * n20, b0 * n01 + b1 * n11 + b2 * n21, b0 * n02 + b1 * n12 + b2 * n22,
        d0 * n00 + d1 * n10 + d2 * n20, d0 * n01 + d1 * n11 + d2 * n21, d0 * n02 + d1 * n12 + d2 * n22,
    )


@kernel(inline=True)
def _dcm(q0: float, q1: float, q2: float, q3: float, out: FloatArray) -> None:
    """Write C_NB(q) (body -> inertial) into the 3x3 array ``out``."""
    e = dcm_entries(q0, q1, q2, q3)
    for k in range(9):
        out[k // 3, k % 3] = e[k]


@kernel(inline=True)
def _angle(q0: float, q1: float, q2: float, q3: float) -> float:
    """Eigenaxis angle in [0, pi] of a unit quaternion (q and -q alike).

    2 atan2(|q_v|, |q0|) rather than the paper's 2 acos(q0): acos cannot resolve
    angles below ~3e-6 deg in float64, atan2 is accurate at every angle.
    """
    return 2.0 * math.atan2(math.sqrt(q1 * q1 + q2 * q2 + q3 * q3), abs(q0))


@kernel(inline=True)
def error_angle(r0: float, r1: float, r2: float, r3: float, q0: float, q1: float, q2: float, q3: float) -> float:
    """Eigenaxis angle Delta-theta between attitude q and reference r: angle of r* (x) q."""
    e = qmul(r0, -r1, -r2, -r3, q0, q1, q2, q3)
    return _angle(e[0], e[1], e[2], e[3])


@kernel(inline=True)
def rotation_vector(q0: float, q1: float, q2: float, q3: float, r0: float, r1: float, r2: float,
                     r3: float) -> tuple[float, float, float, float, float, float, float]:
    """Rotation from attitude q to attitude r, in q's body components: (e1, e2, e3, p0, p1, p2, p3).

    p = q* (x) r with p0 >= 0 (r = q (x) p, the shorter way round); e = axis * angle, angle
    = 2 atan2(|p_v|, p0) in [0, pi] (e -> 2 p_v as the angle -> 0).
    """
    p0, p1, p2, p3 = qmul(q0, -q1, -q2, -q3, r0, r1, r2, r3)
    if p0 < 0.0:
        p0, p1, p2, p3 = -p0, -p1, -p2, -p3
    nv = math.sqrt(p1 * p1 + p2 * p2 + p3 * p3)
    k = 2.0 * math.atan2(nv, p0) / nv if nv > 0.0 else 2.0
    return k * p1, k * p2, k * p3, p0, p1, p2, p3


@kernel
def quat_from_dcm_row(c: FloatArray, out: FloatArray) -> None:
    """Shepperd's method (largest pivot) for C_NB -> q, scalar first, q0 >= 0."""
    tr = c[0, 0] + c[1, 1] + c[2, 2]
    k = 0
    best = tr
    for i in range(3):
        if c[i, i] > best:
            best = c[i, i]
            k = i + 1
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q0, q1, q2, q3 = 0.25 * s, (c[2, 1] - c[1, 2]) / s, (c[0, 2] - c[2, 0]) / s, (c[1, 0] - c[0, 1]) / s
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + c[0, 0] - c[1, 1] - c[2, 2])
        q0, q1, q2, q3 = (c[2, 1] - c[1, 2]) / s, 0.25 * s, (c[0, 1] + c[1, 0]) / s, (c[0, 2] + c[2, 0]) / s
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 - c[0, 0] + c[1, 1] - c[2, 2])
        q0, q1, q2, q3 = (c[0, 2] - c[2, 0]) / s, (c[0, 1] + c[1, 0]) / s, 0.25 * s, (c[1, 2] + c[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 - c[0, 0] - c[1, 1] + c[2, 2])
        q0, q1, q2, q3 = (c[1, 0] - c[0, 1]) / s, (c[0, 2] + c[2, 0]) / s, (c[1, 2] + c[2, 1]) / s, 0.25 * s
    sign = -1.0 if q0 < 0.0 else 1.0
    n = sign / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    out[0], out[1], out[2], out[3] = q0 * n, q1 * n, q2 * n, q3 * n


@kernel(inline=True)
def euler313_entries(t11: float, t12: float, t13: float, t23: float, t31: float, t32: float, t33: float
                     ) -> tuple[float, float, float, float, float, float]:
    """(Psi, Theta, Phi, sin Theta, sin Phi, cos Phi) from entries t_ij of T_BN (paper Section 2.2).

    Theta = atan2(sin Theta, t33), equal to acos(t33) for an exact rotation matrix but
    accurate near the singular attitudes Theta = 0, pi. There (sin Theta < 1e-12) Psi and
    Phi are not separately defined: Psi = 0 and Phi is the combined angle, which keeps
    the kinematics exact (the analytic controller relies on it).
    """
    sth = math.sqrt(t13 * t13 + t23 * t23)
    theta = math.atan2(sth, t33)
    if sth < 1e-12:
        psi = 0.0
        phi = math.atan2(t12, t11) if t33 > 0 else math.atan2(-t12, t11)
        return psi, theta, phi, sth, math.sin(phi), math.cos(phi)
    psi = math.atan2(t31, -t32)
    phi = math.atan2(t13, t23)
    inv = 1.0 / sth
    return psi, theta, phi, sth, t13 * inv, t23 * inv


@kernel(inline=True)
def _euler313(t: FloatArray) -> tuple[float, float, float]:
    """(Psi, Theta, Phi) from the matrix T_BN (see :func:`euler313_entries`)."""
    e = euler313_entries(t[0, 0], t[0, 1], t[0, 2], t[1, 2], t[2, 0], t[2, 1], t[2, 2])
    return e[0], e[1], e[2]


# ----------------------------------------------------------------------------- batched loops
@kernel
def _quat_multiply_batch(a: FloatArray, b: FloatArray, out: FloatArray) -> None:
    for i in range(a.shape[0]):
        r = qmul(a[i, 0], a[i, 1], a[i, 2], a[i, 3], b[i, 0], b[i, 1], b[i, 2], b[i, 3])
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = r


@kernel
def _dcm_batch(q: FloatArray, out: FloatArray) -> None:
    for i in range(q.shape[0]):
        _dcm(q[i, 0], q[i, 1], q[i, 2], q[i, 3], out[i])


@kernel
def _quat_from_dcm_batch(c: FloatArray, out: FloatArray) -> None:
    for i in range(c.shape[0]):
        quat_from_dcm_row(c[i], out[i])


@kernel
def _euler313_batch(t: FloatArray, out: FloatArray) -> None:
    for i in range(t.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = _euler313(t[i])


@kernel
def _angle_batch(q: FloatArray, out: FloatArray) -> None:
    for i in range(q.shape[0]):
        out[i] = _angle(q[i, 0], q[i, 1], q[i, 2], q[i, 3])


@kernel
def _error_angle_batch(q: FloatArray, r: FloatArray, out: FloatArray) -> None:
    for i in range(q.shape[0]):
        out[i] = error_angle(r[i, 0], r[i, 1], r[i, 2], r[i, 3], q[i, 0], q[i, 1], q[i, 2], q[i, 3])


# ----------------------------------------------------------------------------- public API
def _as_batch(x: ArrayLike, tail: tuple[int, ...], name: str) -> tuple[FloatArray, tuple[int, ...]]:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim < len(tail) or arr.shape[arr.ndim - len(tail):] != tail:
        want = "(..., " + ", ".join(str(t) for t in tail) + ")"
        raise ValueError(f"Expected `{name}` to have shape {want}, got {arr.shape}.")
    batch = arr.shape[: arr.ndim - len(tail)]
    return np.ascontiguousarray(arr.reshape((-1, *tail))), batch


def _check_unit(q: FloatArray, name: str) -> None:
    norms = np.sqrt(np.einsum("ij,ij->i", q, q))
    if not np.all(np.isfinite(norms)) or np.any(norms < 1e-12):
        raise ValueError(f"`{name}` must be finite with nonzero norm, got norms {norms[~(norms >= 1e-12)][:3]}")


def quat_multiply(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Hamilton product ``a (x) b`` of scalar-first quaternions, shape (..., 4)."""
    a2, ba = _as_batch(a, (4,), "a")
    b2, bb = _as_batch(b, (4,), "b")
    shape = np.broadcast_shapes(ba, bb)
    a2 = np.ascontiguousarray(np.broadcast_to(a2.reshape((*ba, 4)), (*shape, 4)).reshape(-1, 4))
    b2 = np.ascontiguousarray(np.broadcast_to(b2.reshape((*bb, 4)), (*shape, 4)).reshape(-1, 4))
    out = np.empty_like(a2)
    _quat_multiply_batch(a2, b2, out)
    return out.reshape((*shape, 4))


def quat_conjugate(q: ArrayLike) -> FloatArray:
    """Conjugate ``q* = (q0, -q1, -q2, -q3)``: the inverse of a unit quaternion."""
    q2, batch = _as_batch(q, (4,), "q")
    out: FloatArray = q2 * np.array([1.0, -1.0, -1.0, -1.0])
    return out.reshape((*batch, 4))


def quat_normalize(q: ArrayLike) -> FloatArray:
    """Unit quaternion along ``q``; raises for zero-norm or non-finite input."""
    q2, batch = _as_batch(q, (4,), "q")
    _check_unit(q2, "q")
    out: FloatArray = q2 / np.linalg.norm(q2, axis=1, keepdims=True)
    return out.reshape((*batch, 4))


def dcm_from_quat(q: ArrayLike) -> FloatArray:
    """Rotation matrix C_NB (body -> inertial components) of a unit quaternion."""
    q2, batch = _as_batch(q, (4,), "q")
    out = np.empty((q2.shape[0], 3, 3))
    _dcm_batch(q2, out)
    return out.reshape((*batch, 3, 3))


def quat_from_dcm(c: ArrayLike) -> FloatArray:
    """Unit quaternion (scalar first, q0 >= 0) of a rotation matrix C_NB."""
    c2, batch = _as_batch(c, (3, 3), "c")
    out = np.empty((c2.shape[0], 4))
    _quat_from_dcm_batch(c2, out)
    return out.reshape((*batch, 4))


def rotate(q: ArrayLike, v_body: ArrayLike) -> FloatArray:
    """Inertial components ``v_N = q (x) v_B (x) q*`` of body vectors ``v_B``."""
    c = dcm_from_quat(q)
    out: FloatArray = np.einsum("...ij,...j->...i", c, np.asarray(v_body, dtype=np.float64))
    return out


def euler313_from_dcm(t_bn: ArrayLike) -> FloatArray:
    """(Psi, Theta, Phi) in rad from T_BN = C_NB^T, shape (..., 3).

    Psi, Phi in [-pi, pi], Theta in [0, pi] (paper Section 2.2).
    """
    t2, batch = _as_batch(t_bn, (3, 3), "t_bn")
    out = np.empty((t2.shape[0], 3))
    _euler313_batch(t2, out)
    return out.reshape((*batch, 3))


def dcm_from_euler313(angles: ArrayLike) -> FloatArray:
    """T_BN = R3(Phi) R1(Theta) R3(Psi) from (Psi, Theta, Phi) in rad, shape (..., 3, 3)."""
    a, batch = _as_batch(angles, (3,), "angles")
    sps, cps = np.sin(a[:, 0]), np.cos(a[:, 0])
    sth, cth = np.sin(a[:, 1]), np.cos(a[:, 1])
    sph, cph = np.sin(a[:, 2]), np.cos(a[:, 2])
    t = np.empty((a.shape[0], 3, 3))
    t[:, 0, 0] = cph * cps - sph * cth * sps
    t[:, 0, 1] = cph * sps + sph * cth * cps
    t[:, 0, 2] = sph * sth
    t[:, 1, 0] = -sph * cps - cph * cth * sps
    t[:, 1, 1] = -sph * sps + cph * cth * cps
    t[:, 1, 2] = cph * sth
    t[:, 2, 0] = sth * sps
    t[:, 2, 1] = -sth * cps
    t[:, 2, 2] = cth
    return t.reshape((*batch, 3, 3))


def eigenaxis_angle(q: ArrayLike) -> FloatArray:
    """Rotation angle in [0, pi] rad of unit quaternions (sign-insensitive)."""
    q2, batch = _as_batch(q, (4,), "q")
    out = np.empty(q2.shape[0])
    _angle_batch(q2, out)
    return out.reshape(batch)


def quat_error_angle(q: ArrayLike, q_ref: ArrayLike) -> FloatArray:
    """Eigenaxis angle Delta-theta in [0, pi] rad between two attitudes (paper Section 4); shapes broadcast."""
    a, b = np.broadcast_arrays(np.asarray(q, dtype=np.float64), np.asarray(q_ref, dtype=np.float64))
    q2, batch = _as_batch(a, (4,), "q")
    r2, _ = _as_batch(b, (4,), "q_ref")
    out = np.empty(q2.shape[0])
    _error_angle_batch(np.ascontiguousarray(q2), np.ascontiguousarray(r2), out)
    return out.reshape(batch)
