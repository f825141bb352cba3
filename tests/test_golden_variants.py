"""The precision and realistic variants reproduce their recorded rollouts bit for bit (golden_variants.py)."""

import numpy as np
import pytest
from golden_variants import GOLDEN_VARIANTS, compute

pytestmark = pytest.mark.skipif(not GOLDEN_VARIANTS.exists(),
                                reason=f"no golden variants recorded for this CPU class ({GOLDEN_VARIANTS.name}): "
                                       "python tests/golden_variants.py --write on a known-good commit")


@pytest.fixture(scope="module")
def now():
    return compute()


@pytest.fixture(scope="module")
def recorded():
    with np.load(GOLDEN_VARIANTS) as f:
        return {k: f[k] for k in f.files}


def test_same_keys(now, recorded):
    assert sorted(now) == sorted(recorded)


def test_bit_identical(now, recorded):
    for key, want in recorded.items():
        got = now[key]
        assert got.dtype == want.dtype and got.shape == want.shape, key
        assert got.tobytes() == want.tobytes(), f"{key}: {np.count_nonzero(got != want)} entries differ"
