"""Sensor models: a star tracker (attitude) and a gyro (rates), applied to the delayed true state.

The knobs are ``star_tracker_noise_arcsec``, ``gyro_noise_rad_s_sqrt_hz``, ``gyro_bias_rad_s``,
``gyro_bias_walk_rad_s_sqrt_s`` and ``sensor_delay_s`` (:class:`~ssap_env.realism.knobs.Realism`);
:mod:`ssap_env.realism.runtime` keeps the delay line and the biases and draws the standard normal
numbers these functions scale. Batched over rows, NumPy.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ssap_env.attitude import quat_multiply
from ssap_env.realism.knobs import ARCSEC

__all__ = ["star_tracker_attitude", "gyro_rates"]

FloatArray = NDArray[np.float64]


def star_tracker_attitude(q: FloatArray, noise_arcsec: float | FloatArray, z: FloatArray) -> FloatArray:
    """Measured attitudes (N, 4): a small rotation about the body axes, q (x) exp(dtheta / 2), with
    dtheta = noise (1 sigma per axis, arcsec; one for all rows or one per row, (N, 1)) times the standard normal
    draws ``z`` (N, 3)."""
    dth = noise_arcsec * ARCSEC * z
    ang = np.linalg.norm(dth, axis=1)
    safe = np.where(ang > 0, ang, 1.0)
    dq = np.concatenate([np.cos(0.5 * ang)[:, None],
                         dth * np.where(ang > 0, np.sin(0.5 * ang) / safe, 0.5)[:, None]], axis=1)
    return quat_multiply(q, dq)


def gyro_rates(w: FloatArray, bias: FloatArray, noise_density: float | FloatArray, period: float,
               z: FloatArray | None) -> FloatArray:
    """Measured rates (N, 3), rad/s: the true rates plus the bias, plus white noise of density
    ``noise_density`` (rad/s/sqrt(Hz); one for all rows or one per row, (N, 1)) averaged over one control period
    (s) when ``z`` is given."""
    rates = w + bias
    if z is not None:
        rates = rates + noise_density / math.sqrt(period) * z
    return rates
