"""The vectorizable atan2, asin and exp of the opt-in SIMD closed loop, against libm."""

import math

import numpy as np
import pytest
from numba import njit

from baselines.montecarlo import vector_math as vm

ULP_BOUND = 2.0  # the bound the module's docstring states


@njit(error_model="numpy")
def _atan2_all(y, x, out):
    for i in range(y.size):
        out[i] = vm.atan2(y[i], x[i])


@njit(error_model="numpy")
def _asin_all(x, out):
    for i in range(x.size):
        out[i] = vm.asin(x[i])


@njit(error_model="numpy")
def _exp_all(x, out):
    for i in range(x.size):
        out[i] = vm.exp(x[i])


def _ulps(got, want):
    """|got - want| in units of the last place of want."""
    return np.abs(got - want) / np.spacing(np.abs(want))


def _wide(rng, n):
    """Values of both signs over 22 decades."""
    return rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(-12, 10, n)


def test_atan2_within_two_ulp_of_libm_in_every_quadrant_and_magnitude():
    rng = np.random.default_rng(1)
    n = 400_000
    y, x = _wide(rng, n), _wide(rng, n)
    y[:1000] = x[:1000] * rng.choice([-1.0, 1.0], 1000)  # |y| = |x|, the reduction's edge
    y[1000:2000] = 0.66 * np.abs(x[1000:2000]) * (1 + rng.uniform(-1e-12, 1e-12, 1000))  # Cephes' split
    got = np.empty(n)
    _atan2_all(y, x, got)
    want = np.arctan2(y, x)
    assert _ulps(got, want).max() <= ULP_BOUND


@pytest.mark.parametrize("y, x, want", [
    (0.0, 1.0, 0.0), (0.0, -1.0, math.pi), (-0.0, -1.0, -math.pi), (1.0, 0.0, math.pi / 2),
    (-1.0, 0.0, -math.pi / 2), (0.0, 0.0, 0.0), (1.0, 1.0, math.pi / 4), (-1.0, -1.0, -3 * math.pi / 4),
])
def test_atan2_on_the_axes_and_diagonals(y, x, want):
    got = vm.atan2(y, x)
    assert got == pytest.approx(want, rel=4e-16, abs=0.0)
    assert math.copysign(1.0, got) == math.copysign(1.0, want)


def test_asin_within_two_ulp_of_libm_on_its_whole_domain():
    rng = np.random.default_rng(2)
    x = np.concatenate([rng.uniform(-1.0, 1.0, 200_000), 1.0 - 10.0 ** rng.uniform(-16, -1, 10_000),
                        -(10.0 ** rng.uniform(-300, 0, 10_000)), [-1.0, 1.0, 0.0]])
    got = np.empty_like(x)
    _asin_all(x, got)
    want = np.arcsin(x)
    nonzero = want != 0
    assert _ulps(got[nonzero], want[nonzero]).max() <= ULP_BOUND
    assert (got[~nonzero] == 0).all()


def test_exp_within_two_ulp_of_libm_and_flushes_below_its_domain():
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-708.39, 709.0, 200_000), rng.uniform(-1e-3, 1e-3, 10_000),
                        -(rng.uniform(0, 10, 10_000) ** 2), [0.0, -708.39, 709.0]])
    got = np.empty_like(x)
    _exp_all(x, got)
    assert _ulps(got, np.exp(x)).max() <= ULP_BOUND
    assert vm.exp(0.0) == 1.0
    assert vm.exp(-708.4) == 0.0 and vm.exp(-1e6) == 0.0  # documented flush to zero
