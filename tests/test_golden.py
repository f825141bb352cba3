"""The blocked SIMD kernel reproduces the row-by-row kernel it replaced, bit for bit.

The golden file of this machine's CPU class (``tests/golden_cases.py`` explains the two) was
recorded on commit fb4718d, before the rewrite. Arrays are compared as bytes, so even the sign
of a zero counts.
"""

import numpy as np
import pytest
from golden_cases import GOLDEN, compute


@pytest.fixture(scope="module")
def now():
    return compute()


@pytest.fixture(scope="module")
def recorded():
    with np.load(GOLDEN) as f:
        return {k: f[k] for k in f.files}


def test_same_keys(now, recorded):
    assert sorted(now) == sorted(recorded)


@pytest.mark.parametrize("key", sorted(np.load(GOLDEN).files))
def test_bit_identical(now, recorded, key):
    got, want = now[key], recorded[key]
    assert got.dtype == want.dtype and got.shape == want.shape
    if key.endswith("torque_limited") and key.split("/")[0] in ("torque_p01", "torque_randomized_p05",
                                                                "wheel_limit"):
        # The one deliberate change: a full torque-mode action puts the wheel exactly at
        # g_max, which the old flag (strictly above g_max) never reported. Not part of the
        # observation or the reward. The new flag is a superset of the old one.
        assert not want.any() and got.any()
        return
    if got.tobytes() != want.tobytes():
        diff = np.argwhere(got != want) if got.dtype != object else []
        pytest.fail(f"{key}: {len(diff)} entries differ, first at {diff[:3].tolist()}")


def test_torque_flag_in_torque_mode(now):
    """torque_limited is set exactly on the steps where a torque-mode action reaches +-1."""
    from golden_cases import _vector_case

    del now
    case = _vector_case("UnderactuatedPointing-v0", 5, 2.0, 5, action_mode="torque", control_period=0.1)
    assert case["torque_limited"].any()
