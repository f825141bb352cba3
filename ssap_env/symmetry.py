"""The plant's mirror symmetry: a maneuver reflected through the body's e1-e3 plane is a maneuver too.

The body reflection P_B = diag(1, -1, 1) keeps the (diagonal) inertia, the wheel axes up to sign and a
sensor axis in the e1-e3 plane (the paper's, sigma = (cos lambda, 0, sin lambda)); the inertial reflection
P_N = diag(1, 1, -1) keeps H along N3 as an axial vector. Together they map every trajectory of the plant
to another one, exactly:

* attitude C_NB -> P_N C_NB P_B (a rotation again: both reflections are improper);
* polar vectors (the sensor axis, the target) -> P v in their frame; axial ones (the body rate, H, a
  rotation vector, the wheels' momentum S h) -> -P v: per wheel h -> (-h1, h2), and so the motor
  command, whatever the action mode: a -> (-a1, a2);
* angles, rates' norms, the reward and the success test are unchanged. The target frame F_I (o3 along
  H, tau in the o1-o3 plane) keeps its axes, so C_IB -> P_N C_IB P_B too.

The paper's starts (uniform attitude, wheel momenta uniform in [-H0, H0]) are mirror-invariant; its
target is not: the mirror takes the target's elevation over the plane normal to H from alpha to -alpha
(no reflection keeps both H and a target off that plane). With ``target="random"`` (uniform over the
admissible sphere, symmetric in alpha) a mirrored collection is as likely as the one it was made from, and
behaviour cloning can fit each expert step twice (``training.imitation.bc --mirror``); with the paper's
fixed alpha = 30 deg the mirrored rows are the alpha = -30 deg task. Every map here is a sign flip per
entry; each is its own inverse.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ssap_env.attitude import dcm_from_quat, quat_from_dcm
from ssap_env.layout import OBSERVATIONS, STATE_SIZE, X_H, X_Q, X_W, Layout

__all__ = ["BODY_REFLECTION", "INERTIAL_REFLECTION", "ACTION_SIGNS", "mirror_states", "mirror_inertial",
           "mirror_actions", "observation_signs", "mirror_observations"]

FloatArray = NDArray[np.float64]

BODY_REFLECTION = np.array([1.0, -1.0, 1.0])  # P_B: through the body's e1-e3 plane
INERTIAL_REFLECTION = np.array([1.0, 1.0, -1.0])  # P_N (and P_I): through the plane normal to H
#: per wheel (e1, e2): the wheel momenta, their commands and so every action mode's action
ACTION_SIGNS = np.array([-1.0, 1.0])
_POLAR = BODY_REFLECTION
_AXIAL = -BODY_REFLECTION
#: per field of the observation layouts: the sign of each entry under the mirror
_FIELD_SIGNS: dict[str, NDArray[np.float64]] = {
    "c_ib": np.outer(INERTIAL_REFLECTION, BODY_REFLECTION).reshape(9),
    "rates": _AXIAL, "wheel_momentum": ACTION_SIGNS, "sensor_axis": _POLAR, "target": _POLAR,
    "momentum_direction": _AXIAL, "attitude_error": np.ones(1), "pointing_error": np.ones(1),
    "inertia": np.ones(3), "residual_momentum": np.ones(1), "max_torque": np.ones(1),
    # symlog is odd, so the precision entries flip with the quantities they scale
    "error_vector": _AXIAL, "rates_fine": _AXIAL, "wheel_momentum_offset": ACTION_SIGNS,
}
#: |sigma_y| above this breaks the symmetry (the sensor axis must lie in the e1-e3 plane)
SENSOR_PLANE_TOLERANCE = 1e-6


def _rows(x: ArrayLike, width: int, name: str, dtype: type | None = np.float64) -> NDArray[Any]:
    a = np.asarray(x, dtype=dtype)
    if a.ndim < 1 or a.shape[-1] != width:
        raise ValueError(f"{name} must have {width} entries in its last axis, got shape {a.shape}")
    return a


def _signed(arr: NDArray[Any], signs: FloatArray) -> NDArray[np.floating]:
    """``arr * signs`` in ``arr``'s float dtype (float64 for integer input)."""
    out: NDArray[np.floating] = arr * signs.astype(arr.dtype if arr.dtype.kind == "f" else np.float64)
    return out


def mirror_states(x: ArrayLike) -> FloatArray:
    """Mirrored plant states (..., 9): (q, w, h) -> (quat(P_N C_NB P_B), -P_B w, (-h1, h2)); q0 >= 0 out."""
    s = _rows(x, STATE_SIZE, "x")
    out = np.empty_like(s)
    c = dcm_from_quat(s[..., X_Q:X_Q + 4])
    out[..., X_Q:X_Q + 4] = quat_from_dcm(INERTIAL_REFLECTION[:, None] * c * BODY_REFLECTION[None, :])
    out[..., X_W:X_W + 3] = _AXIAL * s[..., X_W:X_W + 3]
    out[..., X_H:X_H + 2] = ACTION_SIGNS * s[..., X_H:X_H + 2]
    return out


def mirror_inertial(v: ArrayLike) -> FloatArray:
    """Mirrored inertial polar vectors (..., 3), N or F_I components (a target): P_N v."""
    out: FloatArray = INERTIAL_REFLECTION * _rows(v, 3, "v")
    return out


def mirror_actions(a: ArrayLike) -> NDArray[np.floating]:
    """Mirrored actions (..., 2) of any action mode: (-a1, a2); the dtype kept."""
    return _signed(_rows(a, 2, "a", dtype=None), ACTION_SIGNS)


def _layout(size: int) -> tuple[str, Layout]:
    for name, layout in OBSERVATIONS.items():
        if layout.size == size:
            return name, layout
    sizes = {name: layout.size for name, layout in OBSERVATIONS.items()}
    raise ValueError(f"obs must be one of the layouts {sizes} (entries per row; observation_extras are not "
                     f"mirrored), got {size} entries")


def observation_signs(observation: str) -> NDArray[np.float64]:
    """The sign of each entry of the observation layout ``observation`` ("standard" or "precision")."""
    if observation not in OBSERVATIONS:
        raise ValueError(f"observation must be one of {sorted(OBSERVATIONS)}, got {observation!r}")
    return np.concatenate([_FIELD_SIGNS[f.name] for f in OBSERVATIONS[observation].fields])


def mirror_observations(obs: ArrayLike) -> NDArray[np.floating]:
    """Mirrored observations (..., n) of the standard or the precision layout, the dtype kept.

    Raises ValueError if a row's sensor axis leaves the body's e1-e3 plane (then the plant has no mirror).
    """
    arr = np.asarray(obs)
    if arr.ndim < 1:
        raise ValueError(f"obs must have the observation in its last axis, got shape {arr.shape}")
    name, layout = _layout(arr.shape[-1])
    sigma_y = arr[..., layout.at("sensor_axis") + 1]
    if np.any(np.abs(sigma_y) > SENSOR_PLANE_TOLERANCE):
        worst = float(np.max(np.abs(sigma_y)))
        raise ValueError(f"obs: the sensor axis must lie in the body's e1-e3 plane (|sigma_y| <= "
                         f"{SENSOR_PLANE_TOLERANCE:g}) for the mirror to be a symmetry, got |sigma_y| = {worst:g}")
    return _signed(arr, observation_signs(name))
